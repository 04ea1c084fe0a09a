"""Clutter scenes for ``render`` from models compiled once per process (``Task.render_scene``).

:func:`stages.tasks.clutter.models.final_scene` compiles a new MuJoCo model for every
episode, a good share of what a clutter frame costs to render with the YCB meshes
(docs/performance.md, "Measured choices"). An episode's objects are a few of the task's assets, so :func:`render_scene`
compiles one :class:`~stages.tasks.clutter.models.PoolScene` per *set* of (asset,
collision) kinds an episode holds (about 200 sets with the defaults, cached per process),
writes the episode's bin into it at run time as ``simulate`` does, and poses the objects.

The set, not the episode's object order, picks the model, and each episode starts from
``mj_resetData``: a frame never depends on the episodes the process rendered before, so
the render output is the same bytes whatever the worker count.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from schemas.depth import MASK_CONTAINER, MASK_FIRST_OBJECT, MASK_GROUND
from stages.tasks import ycb
from stages.tasks.base import RenderScene
from stages.tasks.clutter.models import ObjectShape, PoolScene, episode_container
from stages.tasks.container import Container
from stages.tasks.physics import FINAL_POSE_COLUMNS, PhysicsParams

# The bin is compiled at this size and rescaled per episode (geom sizes and bounds).
_COMPILED_BIN = Container(0.0, 0.0, 0.0, 1.0, 1.0, 0.5, 0.02)
CACHED_MODELS = 256  # per process; a model of the default assets holds about 1 MB


@functools.lru_cache(maxsize=CACHED_MODELS)
def _kind_pool(assets_dir: str, folder: str, kinds: tuple[tuple[str, str], ...], physics: PhysicsParams) -> PoolScene:
    """One body per entry of ``kinds`` (sorted (asset, collision) pairs, repeats allowed);
    ``folder``: the setting ``assets_dir`` resolved (the cache tells projects apart by it)."""
    shapes = tuple(ObjectShape.of(ycb.load_asset(folder, asset), collision) for asset, collision in kinds)
    return PoolScene(_COMPILED_BIN, physics, shapes, assets_dir, "clutter_placement_render")


def render_scene(episode: dict, objects: list[dict], physics: PhysicsParams) -> RenderScene:
    """The episode at rest, as :func:`~stages.tasks.clutter.models.final_scene` rebuilds it.

    The model is shared by the episodes of the same kinds: the scene is valid until the
    next call in this process. Object ``i`` takes instance id ``MASK_FIRST_OBJECT + i``.
    """
    kinds = [(row["asset"], row["collision"]) for row in objects]
    ordered = tuple(sorted(kinds))
    pool = _kind_pool(episode["assets_dir"], str(ycb.resolve_assets_dir(episode["assets_dir"])), ordered, physics)
    free = list(range(len(ordered)))
    slot_of_object = []  # object i -> its pool body: the first unused body of its kind
    for kind in kinds:
        slot = next(j for j in free if ordered[j] == kind)
        free.remove(slot)
        slot_of_object.append(slot)
    mujoco.mj_resetData(pool.model, pool.data)
    pool.set_container(episode_container(episode))
    labels = np.zeros(pool.model.ngeom + 1, dtype=np.uint8)
    labels[pool.ground] = MASK_GROUND
    labels[pool.part_geoms] = MASK_CONTAINER
    for i, slot in enumerate(slot_of_object):
        labels[pool.geoms[slot]] = MASK_FIRST_OBJECT + i

    def pose(rows: list[dict]) -> None:
        for slot, row in zip(slot_of_object, rows):
            a = pool.qpos_adr[slot]
            pool.data.qpos[a : a + 7] = [row[k] for k in FINAL_POSE_COLUMNS]
        mujoco.mj_forward(pool.model, pool.data)

    pose(objects)
    return RenderScene(pool.model, pool.data, labels, pose)

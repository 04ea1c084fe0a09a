"""The stacking task's MuJoCo models: the box assets, the compiled scenes the episodes run in
(cached per tuple of box types), and the final scene rebuilt from table rows for rendering.

Object ``i`` is the free box body ``o<i>`` (geom ``o<i>/box``), the placed box last; the
ground plane is ``ground``. Units: metres, kilograms, seconds; world frame, z up.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pipeline.errors import InputError
from stages.tasks.base import GROUND_RGBA
from stages.tasks.physics import PhysicsParams, free_joint_addresses, pose_at_rest, set_sleep
from stages.tasks.stacking.params import CONTACT_SOLIMP, StackingParams
from stages.tasks.ycb import YcbAsset, add_box_body, assets_base, load_asset, resolve_assets_dir

STACK_RGBA = (0.6, 0.6, 0.6, 1.0)
PLACED_RGBA = (0.25, 0.5, 0.85, 1.0)


# --- assets and compiled models -------------------------------------------------------------


def asset_folder(setting: str, base: str) -> str:
    """The absolute asset folder of a setting; ``base`` (:func:`~stages.tasks.ycb.assets_base`) resolves a
    relative one. Not cached: on a worker the same setting may map to another shipped copy."""
    return str(resolve_assets_dir(setting, Path(base)))


@functools.lru_cache(maxsize=8)
def cached_assets(folder: str, names: tuple[str, ...]) -> dict[str, YcbAsset]:
    """The named assets of ``folder``, read and validated once per process."""
    return {name: load_asset(folder, name) for name in names}


def stacking_assets(p: StackingParams) -> dict[str, YcbAsset]:
    """Every box type the params name, by folder name.

    Raises:
        InputError: A missing or unreadable asset folder, ``meta.json`` or collision part,
            or a mass that is not positive (:func:`stages.tasks.ycb.load_asset`).
    """
    names = tuple(sorted(set(p.stack_box_types) | set(p.placed_box_types)))
    try:
        return cached_assets(asset_folder(p.assets_dir, str(assets_base())), names)
    except InputError as error:
        raise InputError(f"tasks.stacking.{error}" if str(error).startswith("assets_dir") else str(error)) from None


def build_spec(assets: tuple[YcbAsset, ...], physics: PhysicsParams,
               solimp: tuple[float, float, float] = CONTACT_SOLIMP) -> mujoco.MjSpec:
    """The scene: the ground plane ``ground`` and one free box body ``o<i>`` per asset, in order.

    The last asset is the placed box. Nothing else has a geom (the render stage's contract).
    ``solimp`` is MuJoCo's (d0, dwidth, width) of every geom, with the default midpoint and power.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "stacking"
    spec.option.timestep = physics.timestep_s
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{physics.integrator.upper()}")
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.worldbody.add_light(pos=[0.0, 0.0, 4.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    f = physics.friction
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50.0, 50.0, 0.1],
                            friction=[f, 0.005, 0.0001], rgba=list(GROUND_RGBA))
    for i, asset in enumerate(assets):
        add_box_body(spec.worldbody, asset, f"o{i}", f, rgba=PLACED_RGBA if i == len(assets) - 1 else STACK_RGBA)
    for geom in spec.geoms:
        geom.solimp = [*solimp, 0.5, 2.0]
    return spec


@dataclass(frozen=True)
class CompiledScene:
    """A compiled scene and what the episode loop looks up in it (one per tuple of box types).

    Attributes:
        body_ids: body id of object ``o<i>``, in object order.
        qpos_adr, qvel_adr: start of each object's free joint in ``qpos`` (7) and ``qvel`` (6).
        object_of_geom: object index of every geom, -1 for the ground.
        geoms: geom id of every object's box.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    body_ids: list[int]
    qpos_adr: np.ndarray
    qvel_adr: np.ndarray
    object_of_geom: np.ndarray
    geoms: list[int]

    def poses(self) -> np.ndarray:
        """Body poses (n, 7) ``[x, y, z, qw, qx, qy, qz]`` of every object (a copy)."""
        return self.data.qpos[(self.qpos_adr[:, None] + np.arange(7)).ravel()].reshape(-1, 7).copy()

    def set_pose(self, i: int, pose: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr[i] : self.qpos_adr[i] + 7] = pose


_DATA: dict[int, mujoco.MjData] = {}  # model signature -> the process's one MjData for it


def _data_for(model: mujoco.MjModel) -> mujoco.MjData:
    """An MjData for ``model``, shared by every model of the same structure (MuJoCo's signature).

    Allocating one costs as much as a good part of an episode; models that differ only in box
    sizes and masses have the same signature, so MuJoCo accepts one data for all of them.
    Every episode resets it.
    """
    if model.signature not in _DATA:
        _DATA[model.signature] = mujoco.MjData(model)
    return _DATA[model.signature]


@functools.lru_cache(maxsize=2048)  # a model is about 30 kB
def compiled_scene(folder: str, names: tuple[str, ...], timestep_s: float, integrator: str, friction: float,
              solimp: tuple[float, float, float], sleep_tolerance_m_s: float = 0.0) -> CompiledScene:
    """A compiled scene per tuple of box types (and model options), per process.

    The cache saves building and compiling one for the box tuples that recur (those of 1 or
    2 stack members soon do).
    Callers never change the model and reset the data at every episode start, so sharing
    is safe.
    """
    physics = PhysicsParams(timestep_s=timestep_s, integrator=integrator, friction=friction)
    assets = cached_assets(folder, tuple(sorted(set(names))))
    model = build_spec(tuple(assets[n] for n in names), physics, solimp).compile()
    set_sleep(model, sleep_tolerance_m_s)
    body_ids = [model.body(f"o{i}").id for i in range(len(names))]
    qpos_adr, qvel_adr = free_joint_addresses(model, body_ids)
    object_of_geom = np.array([body_ids.index(b) if b in body_ids else -1 for b in model.geom_bodyid], dtype=int)
    geoms = [model.geom(f"o{i}/box").id for i in range(len(names))]
    return CompiledScene(model, _data_for(model), body_ids, qpos_adr, qvel_adr, object_of_geom, geoms)


# --- rebuilding a final scene ---------------------------------------------------------------


def final_spec(episode: dict, objects: list[dict], physics: PhysicsParams) -> mujoco.MjSpec:
    """The uncompiled scene :func:`final_scene` compiles: the ground and one box body per object row.

    The boxes come from the rows themselves (size, box pose in the body frame, mass), so no
    asset folder is read.
    """
    return build_spec(tuple(asset_from_row(row) for row in objects), physics)


def final_scene(episode: dict, objects: list[dict], physics: PhysicsParams) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The episode's scene at rest, rebuilt from its table rows (:func:`final_spec`, compiled and
    posed; for rendering and the corrective actions, a fresh model the caller may edit)."""
    model = final_spec(episode, objects, physics).compile()
    data = mujoco.MjData(model)
    pose_at_rest(model, data, objects)
    return model, data


def asset_from_row(row: dict) -> YcbAsset:
    """The box of an objects-table row, as a :class:`YcbAsset` with no collision parts."""
    half = np.array([row[f"box_half_{k}_m"] for k in "xyz"])
    return YcbAsset(
        name=row["asset"], kind="box", mass_kg=row["mass_kg"], density_kg_m3=row["mass_kg"] / float(np.prod(2 * half)),
        bounds_m=np.zeros((2, 3)), centroid_m=np.zeros(3), parts=(), box_half_extents_m=half,
        box_pos_m=np.array([row[f"box_pos_{k}_m"] for k in "xyz"]),
        box_quat_wxyz=np.array([row[f"box_q{k}"] for k in "wxyz"]),
    )

"""The task interface and registry.

A task turns (its parameters, an episode index, a seeded generator) into one simulated
episode: a scene sampler, a MuJoCo model, a settle/stop rule (:mod:`stages.tasks.physics`)
and, downstream, an instructor success rule and an outcome feature extractor. Tasks are
registered by name with :data:`TASKS`; a variant is a one-line registration over the same
factory (the dm_control way), never a copy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.params import Section
from pipeline.registry import Registry
from pipeline.shipping import ShippedFolder
from schemas.table import McapProfile, TableSchema

GROUND_RGBA = (0.55, 0.4, 0.25, 1.0)  # the ground of every task, in MuJoCo scenes and the trajectory view


class TaskParams(Section):
    """Base of every task's ``tasks.<task>`` block: its scene's keys (and, for a placement
    task, the blocks of :mod:`stages.tasks.settings`)."""

    episodes: int = Field(1, ge=1, le=10_000_000, description="episodes to simulate")

    def scene(self) -> dict[str, Any]:
        """The keys that shape the simulated episodes (what ``simulate`` records the hash of)."""
        return self.model_dump(mode="json")


@dataclass(frozen=True)
class SceneBox:
    """A box drawn in the trajectory view: its frame, pose in that frame and full size (m)."""

    entity: str
    frame: str
    position: tuple[float, float, float]
    quaternion_wxyz: tuple[float, float, float, float]
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass
class EpisodeResult:
    """Everything one episode produces, before it is gathered into shard tables and MCAP.

    ``trajectory_times_s`` has shape (T,), ``trajectory_poses`` shape (T, n_objects, 7) with
    each row ``[x, y, z, qw, qx, qy, qz]`` in the world frame.
    """

    episode: dict[str, Any]
    objects: list[dict[str, Any]]
    trajectory_times_s: np.ndarray
    trajectory_poses: np.ndarray
    scene: list[SceneBox] = field(default_factory=list)
    static_frames: dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]] = field(
        default_factory=dict
    )  # frame -> (position, quaternion wxyz) in the world frame


@dataclass
class RenderScene:
    """An episode's scene at rest as ``render`` casts rays into it (world frame, metres).

    Attributes:
        model, data: The MuJoCo model and its state, posed at rest (kinematics done).
        labels: (ngeom + 1,) uint8 instance id of every geom, the last entry 0 for "no geom"
            (the layout of :func:`stages.depth.raycast.geom_labels`).
        pose: ``(object rows) -> None``: puts object ``i`` at row ``i``'s ``final_*`` pose and
            updates the kinematics (for the frame before the release).
    """

    model: Any
    data: Any
    labels: np.ndarray
    pose: Callable[[list[dict]], None]


@dataclass(frozen=True)
class Task:
    """A registered task: its parameter model, schemas and the functions that run it.

    Attributes:
        name: registry name, e.g. ``cuboid_placement``.
        params_model: the pydantic model of its ``tasks.<name>`` block in ``params.yaml``.
        episode_schema, object_schema: the Parquet tables ``simulate`` writes.
        trajectory_profile: the MCAP layout of its trajectory shards.
        features_schema: the table ``features`` writes.
        simulate_episode: ``(task params, physics params, episode, rng) -> EpisodeResult``.
        extract_features: ``(episodes table, objects table, bounds tolerance in m) -> features table``
            for the episodes whose status is ``ok``.
        final_scene: ``(episode row, object rows, physics params) -> (MjModel, MjData)``: the
            episode's scene at rest, rebuilt from its table rows, for rendering. Object ``i``
            is the body ``o<i>`` (its geoms ``o<i>/...``: a box, or convex mesh parts); the container's geoms are
            ``container/<part>``; the ground plane is ``ground``.
        mode_features: the feature columns failure modes are clustered on.
        feature_words: column -> (low word, high word) for readable mode keys, by priority.
        defaults: overrides of ``params_model``'s defaults for this variant.
        preflight: ``(task params) -> None``, run by ``simulate`` before any shard starts:
            checks what the params point at outside themselves (asset files) and raises
            :class:`pipeline.errors.InputError` naming the key, so a bad asset folder is one
            clear error rather than one failure per worker.
        files: ``(task params) -> folders``: the folders outside the params that the task's
            shards read (:class:`pipeline.shipping.ShippedFolder`, e.g. its YCB assets), shipped
            to every dask worker so that a worker needs no copy of them.
        scene_before_release: ``(object rows) -> object rows``, for a task whose camera also
            sees the scene just before the placement (the settled clutter or stack): rows
            whose ``final_*`` pose columns hold each object's pose at the release, the
            released object out of sight (:func:`stages.tasks.physics.rows_before_release`).
            ``render`` poses ``final_scene``'s model with them for a second frame.
        render_scene: ``(episode row, object rows, physics params) -> RenderScene``, the same
            geometry as ``final_scene`` from models compiled once per process; ``render``
            uses it when set (compiling a mesh scene can cost as much as casting its rays).
        kind: which stages run on it: ``placement`` (simulate, features, modes, labels, the
            imaging and learning stages) or ``pile`` (simulate and the pile stages).
        release_point: ``(episode row, object rows) -> (x, y, z)``, where the robot lets go
            of the released object (world frame, metres), for a task with a frame before the
            release: the gripper stands there in that frame (``render.randomise``, the
            robustness suite's ``occluder`` shift).
        final_spec: ``(episode row, object rows, physics params) -> mujoco.MjSpec``, the
            uncompiled scene that ``final_scene`` compiles (the same bodies, geoms and
            options, objects not yet posed), for a caller that adds bodies before compiling:
            the corrective actions' pusher (:mod:`stages.actions`).
        rest_rows: ``(model, data, object rows) -> object rows``: the rows of a scene built by
            ``final_scene`` (or ``final_spec``) as the scene now is, tabulated as ``simulate``
            tabulates an episode's end: ``final_*`` poses, speeds, contacts at rest (the
            other columns kept); what a corrective action leaves is judged from them.
        release_again: ``(model, data, object rows, judged, task params, rng) -> (drawn,
            fall time in s)``: in a scene built by ``final_scene``, puts object ``judged`` at
            a release drawn afresh from ``rng`` with the task's own release perturbation
            above the scene as it now is (pose and velocity in ``data``, world frame);
            ``drawn`` maps each drawn value's name (with its unit) to the value. For a task
            whose release is relative to other objects (a stack): the corrective actions
            ``regrasp_and_place`` and ``clear_and_restart`` release with it.
        drawn_placements: ``(task params, rng) -> {object: {name: value}}``: what the task's
            sampler draws first from an episode's generator, for each placement it judges
            (keyed by object index as in ``features``), as named numbers with their units;
            ``simulate_episode`` with a fresh generator of the same seed draws the same
            values. Stage ``enrich`` learns where each mode arises over them and screens
            candidate episodes with them before simulating any.
    """

    name: str
    params_model: type[TaskParams]
    episode_schema: TableSchema
    object_schema: TableSchema
    trajectory_profile: McapProfile
    features_schema: TableSchema
    simulate_episode: Callable[..., EpisodeResult]
    extract_features: Callable[[pa.Table, pa.Table, float], pa.Table]
    final_scene: Callable[..., tuple[Any, Any]]
    mode_features: tuple[str, ...] = ()
    feature_words: dict[str, tuple[str, str]] = field(default_factory=dict)
    doc: str = ""
    defaults: dict[str, Any] = field(default_factory=dict)
    preflight: Callable[[Section], Any] | None = None
    files: Callable[[Section], tuple[ShippedFolder, ...]] | None = None
    scene_before_release: Callable[[list[dict]], list[dict]] | None = None
    render_scene: Callable[..., RenderScene] | None = None
    kind: Literal["placement", "pile"] = "placement"
    release_point: Callable[[dict, list[dict]], tuple[float, float, float]] | None = None
    final_spec: Callable[..., Any] | None = None
    rest_rows: Callable[[Any, Any, list[dict]], list[dict]] | None = None
    release_again: Callable[..., tuple[dict[str, float], float]] | None = None
    drawn_placements: Callable[..., dict[int, dict[str, float]]] | None = None

    def shipped_folders(self, params: Section) -> tuple[ShippedFolder, ...]:
        """The folders this task's shards read with ``params`` (:attr:`files`), none without it."""
        return self.files(params) if self.files is not None else ()

    def default_params(self) -> TaskParams:
        return self.params_model(**self.defaults)


TASKS: Registry[Task] = Registry("task")

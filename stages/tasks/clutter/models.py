"""The clutter task's MuJoCo models: asset shapes, the per-process pool model, the rebuilt final scene.

:mod:`stages.tasks.clutter.task` samples and simulates episodes in the
:class:`PoolScene` of this module (one compiled model per parameter set and process, the
bodies it does not use parked); :func:`final_scene` rebuilds an episode at rest from its
table rows, and :mod:`stages.tasks.clutter.render` does the same from cached models.

Object ``i`` of an episode is the body ``o<i>`` in :func:`final_scene` (the manipuland is
``o0``), its geoms ``o<i>/cNN`` (the asset's convex parts) or ``o<i>/box``. Units: metres,
kilograms, seconds; poses in the world frame (z up, the ground at z = 0).
"""

from __future__ import annotations

import contextlib
import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.errors import InputError
from stages.tasks import ycb
from stages.tasks.base import GROUND_RGBA
from stages.tasks.clutter.scene import ClutterPlacementParams
from stages.tasks.container import CONTAINER_PARTS, CONTAINER_RGBA, Container
from stages.tasks.physics import PhysicsParams, free_joint_addresses, pose_at_rest, set_sleep, static_kinematics

MANIPULAND_RGBA = (0.95, 0.8, 0.1, 1.0)  # the yellow condiment bottle
CLUTTER_RGBA = (0.6, 0.6, 0.6, 1.0)
PARK_Z_M = 20.0  # parked bodies wait this high, far above any scene
CONTACT_TIMECONST_STEPS = 2.0  # contact solref time constant, in physics steps (MuJoCo: >= 2)

# --- assets --------------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectShape:
    """One asset as it collides (mesh frame, metres).

    ``collision`` is ``hulls`` (the asset's convex parts) or ``box`` (its oriented
    bounding box, ``meta.json`` ``box_primitive``); ``vertices`` (V, 3) are the collision
    shape's vertices and ``radius_m`` bounds them about the asset's centroid.
    """

    asset: ycb.YcbAsset
    collision: str
    vertices: np.ndarray
    radius_m: float

    @classmethod
    def of(cls, asset: ycb.YcbAsset, collision: str = "hulls") -> ObjectShape:
        if collision == "box":
            rotation = np.empty(9)
            mujoco.mju_quat2Mat(rotation, asset.box_quat_wxyz / np.linalg.norm(asset.box_quat_wxyz))
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * asset.box_half_extents_m
            vertices = asset.box_pos_m + corners @ rotation.reshape(3, 3).T
        else:
            vertices = np.concatenate([v for v, _ in asset.parts])
        return cls(asset, collision, vertices, float(np.linalg.norm(vertices - asset.centroid_m, axis=1).max()))

    @classmethod
    def for_task(cls, asset: ycb.YcbAsset, box_primitives: bool) -> ObjectShape:
        """The shape the task gives ``asset``: its box when ``box_primitives`` and it is a box."""
        return cls.of(asset, "box" if box_primitives and asset.kind == "box" else "hulls")


@functools.lru_cache(maxsize=8)
def _shapes(assets_dir: str, names: tuple[str, ...], keys: tuple[str, ...], box_primitives: bool,
            ) -> tuple[ObjectShape, ...]:
    """The validated shapes of ``names``; errors name the params key (``keys[i]``) of each."""
    folder = ycb.resolve_assets_dir(assets_dir)
    shapes = []
    for name, key in zip(names, keys):
        try:
            shapes.append(ObjectShape.for_task(ycb.load_asset(str(folder), name), box_primitives))
        except InputError as error:
            raise InputError(f"tasks.clutter_placement.{key}: {name!r}: {error}") from None
    return tuple(shapes)


def scene_shapes(p: ClutterPlacementParams) -> tuple[ObjectShape, ...]:
    """The manipuland's shape then every clutter asset's, validated (cached per process).

    Raises:
        InputError: A missing ``assets_dir``, a missing or unreadable object folder, a
            mass that is not positive or a non-convex collision part; the message names
            the ``tasks.clutter_placement`` key that asked for it.
    """
    folder = _assets_folder(p)
    keys = ("manipuland", *(f"clutter_assets[{i}]" for i in range(len(p.clutter_assets))))
    return _shapes(folder, (p.manipuland, *p.clutter_assets), keys, p.box_primitives)


# --- models --------------------------------------------------------------------------


def _base_spec(physics: PhysicsParams, name: str) -> mujoco.MjSpec:
    """A spec with the options, light and ground plane ``ground``."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.option.timestep = physics.timestep_s
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{physics.integrator.upper()}")
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1],
                            friction=[physics.friction, 0.005, 0.0001], rgba=list(GROUND_RGBA))
    return spec


def _add_container(spec: mujoco.MjSpec, container: Container, friction: float) -> None:
    """The bin as the static body ``container`` with box geoms ``container/<part>`` (as :meth:`Container.mjcf`)."""
    body = spec.worldbody.add_body(name="container", pos=[container.x_m, container.y_m, 0.0],
                                   quat=list(container.quaternion_wxyz()))
    for name, pos, half in container.parts():
        body.add_geom(name=f"container/{name}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(pos), size=list(half),
                      friction=[friction, 0.005, 0.0001], rgba=list(CONTAINER_RGBA))


def _add_object(spec: mujoco.MjSpec, shape: ObjectShape, body_name: str, physics: PhysicsParams, rgba,
                pos=(0.0, 0.0, 0.0)) -> mujoco.MjsBody:
    """A free body of the shape (geoms ``<body_name>/cNN`` or ``<body_name>/box``), contacts at the step's time constant."""
    if shape.collision == "box":
        body = ycb.add_box_body(spec.worldbody, shape.asset, body_name, physics.friction, rgba=rgba)
    else:
        body = ycb.add_mesh_body(spec, spec.worldbody, shape.asset, body_name, physics.friction, rgba=rgba)
    body.pos = list(pos)
    for geom in body.geoms:
        geom.solref = [CONTACT_TIMECONST_STEPS * physics.timestep_s, 1.0]
    return body


class PoolScene:
    """One compiled model for every episode of a parameter set (module docstring).

    Bodies: ``container/<part>`` (static, one box geom each, compiled at the largest
    scale so MuJoCo's bounding volumes stay conservative when an episode shrinks them),
    then ``pool/<k>`` for the manipuland (k = 0) and each clutter asset (k = 1 + its index
    in ``clutter_assets``), parked at :meth:`park_position` when the model is reset.
    """

    def __init__(self, largest: Container, physics: PhysicsParams, shapes: tuple[ObjectShape, ...], assets_dir: str,
                 model_name: str = "clutter_placement_pool", sleep_tolerance_m_s: float = 0.0) -> None:
        self.shapes = shapes
        self.assets_dir = assets_dir
        spec = _base_spec(physics, model_name)
        for name, _, half in largest.parts():
            body = spec.worldbody.add_body(name=f"container/{name}")
            body.add_geom(name=f"container/{name}", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half),
                          friction=[physics.friction, 0.005, 0.0001])
        for k, shape in enumerate(shapes):
            body = _add_object(spec, shape, f"pool/{k}", physics, CLUTTER_RGBA, pos=self.park_position(k))
            body.gravcomp = 1.0  # MuJoCo compensates gravity only if some body has it at compile time
        self.model = spec.compile()
        set_sleep(self.model, sleep_tolerance_m_s)  # parked bodies sleep too: they cost nothing
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.part_bodies = [m.body(f"container/{name}").id for name in CONTAINER_PARTS]
        self.part_geoms = [m.geom(f"container/{name}").id for name in CONTAINER_PARTS]
        self.bodies = [m.body(f"pool/{k}").id for k in range(len(shapes))]
        self.geoms = [np.flatnonzero(m.geom_bodyid == b) for b in self.bodies]
        self.qpos_adr, self.qvel_adr = free_joint_addresses(m, self.bodies)
        self.ground = m.geom("ground").id

    @staticmethod
    def park_position(k: int) -> tuple[float, float, float]:
        return (0.0, 2.0 * k, PARK_Z_M)

    def set_container(self, container: Container) -> None:
        """Write the bin's size and pose into the model (parts in world coordinates)."""
        m = self.model
        c, s = math.cos(container.yaw_rad), math.sin(container.yaw_rad)
        quat = container.quaternion_wxyz()
        for (_, pos, half), b, g in zip(container.parts(), self.part_bodies, self.part_geoms):
            m.body_pos[b] = (container.x_m + c * pos[0] - s * pos[1], container.y_m + s * pos[0] + c * pos[1], pos[2])
            m.body_quat[b] = quat
            m.geom_size[g] = half
            m.geom_aabb[g] = (0.0, 0.0, 0.0, *half)
            m.geom_rbound[g] = math.sqrt(sum(h * h for h in half))

    def reset(self, container: Container, active: list[int]) -> None:
        """Reset the state; collisions and gravity on for the ``active`` pool bodies only, all parked."""
        mujoco.mj_resetData(self.model, self.data)
        self.set_container(container)
        for k in range(len(self.bodies)):
            self.activate(k, k in active)
        static_kinematics(self.model, self.data)  # the bin's parts where this episode put them

    @contextlib.contextmanager
    def colliding_only(self, k: int, others: list[int]):
        """While the block runs, MuJoCo collides pool body ``k`` with the pool bodies ``others`` and nothing else.

        MuJoCo then tests only those geom pairs (a pair collides when one geom's contype
        shares a bit with the other's conaffinity); their contacts are the same.
        """
        m = self.model
        saved = m.geom_contype.copy(), m.geom_conaffinity.copy()
        m.geom_contype[:], m.geom_conaffinity[:] = 0, 0
        for i in others:
            m.geom_contype[self.geoms[i]] = 1
        m.geom_conaffinity[self.geoms[k]] = 1
        try:
            yield
        finally:
            m.geom_contype[:], m.geom_conaffinity[:] = saved

    def activate(self, k: int, on: bool) -> None:
        m = self.model
        m.body_gravcomp[self.bodies[k]] = 0.0 if on else 1.0
        m.geom_contype[self.geoms[k]] = int(on)
        m.geom_conaffinity[self.geoms[k]] = int(on)

    def place(self, k: int, centroid: np.ndarray, quat: np.ndarray) -> None:
        """Put pool body ``k`` at rest with its centroid at ``centroid`` (world) and orientation ``quat``."""
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, quat)
        a = self.qpos_adr[k]
        self.data.qpos[a : a + 3] = centroid - rotation.reshape(3, 3) @ self.shapes[k].asset.centroid_m
        self.data.qpos[a + 3 : a + 7] = quat
        self.data.qvel[self.qvel_adr[k] : self.qvel_adr[k] + 6] = 0.0

    def centroid(self, k: int) -> np.ndarray:
        """World position of pool body ``k``'s centroid (after kinematics)."""
        b = self.bodies[k]
        return self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ self.shapes[k].asset.centroid_m

    def top_z(self, k: int) -> float:
        """Highest world z of pool body ``k``'s collision vertices (after kinematics)."""
        b = self.bodies[k]
        return float(self.data.xpos[b][2] + (self.shapes[k].vertices @ self.data.xmat[b][6:9]).max())


def pool_scene(p: ClutterPlacementParams, physics: PhysicsParams) -> PoolScene:
    """The task's pool model (cached per process and asset folder: the folder ``assets_dir``
    resolves to here, a shipped copy's named by its content).

    Raises:
        InputError: A missing ``assets_dir``, named as ``tasks.clutter_placement.assets_dir``.
    """
    return _pool_scene(p, physics, _assets_folder(p))


def _assets_folder(p: ClutterPlacementParams) -> str:
    """The folder ``assets_dir`` resolves to; a missing one is an InputError naming the key."""
    try:
        return str(ycb.resolve_assets_dir(p.assets_dir))
    except InputError as error:
        raise InputError(f"tasks.clutter_placement.{error}") from None


@functools.lru_cache(maxsize=4)
def _pool_scene(p: ClutterPlacementParams, physics: PhysicsParams, folder: str) -> PoolScene:
    big, c = p.container_scale[1], p.nominal_container
    largest = Container(0.0, 0.0, 0.0, c.inner_x_m * big, c.inner_y_m * big, c.height_m * big, c.wall_m)
    return PoolScene(largest, physics, scene_shapes(p), p.assets_dir, sleep_tolerance_m_s=p.sleep_tolerance_m_s)


# --- rebuilding a final scene --------------------------------------------------------


def episode_container(episode: dict) -> Container:
    """The bin of an episodes-table row."""
    return Container(
        episode["container_x_m"], episode["container_y_m"], episode["container_yaw_rad"],
        episode["container_inner_x_m"], episode["container_inner_y_m"], episode["container_height_m"],
        episode["wall_thickness_m"],
    )


def final_scene(episode: dict, objects: list[dict], physics: PhysicsParams) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The MuJoCo scene of an episode at rest, rebuilt from its table rows (for rendering).

    Bodies ``o<i>`` (the objects' convex parts, geoms ``o<i>/cNN``), the bin ``container``
    (geoms ``container/<part>``) and the ground plane ``ground``; nothing else. The assets
    are read from the episode's ``assets_dir`` (the rows name them; the meshes are not in
    the tables).

    Args:
        episode: a row of the episodes table (``clutter.episodes``).
        objects: that episode's rows of the objects table, in object order.
    """
    model = final_spec(episode, objects, physics).compile()
    data = mujoco.MjData(model)
    pose_at_rest(model, data, objects)
    return model, data


def final_spec(episode: dict, objects: list[dict], physics: PhysicsParams) -> mujoco.MjSpec:
    """The scene :func:`final_scene` compiles, as an :class:`mujoco.MjSpec` (objects not yet posed)."""
    container = episode_container(episode)
    folder = str(ycb.resolve_assets_dir(episode["assets_dir"]))
    spec = _base_spec(physics, "clutter_placement")
    _add_container(spec, container, physics.friction)
    for i, row in enumerate(objects):
        shape = ObjectShape.of(ycb.load_asset(folder, row["asset"]), row["collision"])
        _add_object(spec, shape, f"o{i}", physics, MANIPULAND_RGBA if i == 0 else CLUTTER_RGBA)
    return spec

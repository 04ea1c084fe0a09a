"""Cuboid placement (SPEC A1, thesis sec. 4.2): cuboids dropped towards an open container.

Sampling, in this order, from the episode's generator (every range is in ``params.yaml``
under ``tasks.<name>``):

- container scale per axis ``d_c ~ U([0.7, 1.3]^3)`` of the nominal container (inner
  0.5 x 0.5 x 0.25 m, walls 0.02 m; the thesis's nominal width W is ``inner_x_m``);
- container pose uniform in SE(2): x, y ~ U[-e, e] (``ground_half_extent_m``), yaw ~ U[-pi, pi);
- ``n ~ U{1..5}`` cuboids, then for each: sides ``d_i ~ U([0.1, 0.3]^3)`` m, a drop offset
  from the container centre ``U([-2W, 2W]^2)`` along the world axes, and roll, pitch, yaw
  ``~ U([0, pi]^3)`` (extrinsic x-y-z).

Each cuboid is released at rest with its bounding sphere ``release_clearance_m`` above the
rim; overlaps between cuboids at release are detected with MuJoCo's collision pass and
rectified by lifting the later cuboid above the other's bounding sphere. Then everything
falls until it rests (:func:`stages.tasks.physics.settle`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import Field

from pipeline.params import FloatRange, IntRange
from schemas.features import CLUSTER_FEATURES, FEATURE_WORDS, FEATURES_V1
from schemas.placement import EPISODES_V1, OBJECTS_V1, TRAJECTORY_V1
from stages.tasks.base import GROUND_RGBA, TASKS, EpisodeResult, SceneBox, Task
from stages.tasks.container import (
    CONTAINER_PARTS,
    Container,
    NominalContainer,
    drawn_container,
    drawn_offset,
    sample_container,
)
from stages.tasks.physics import FINAL_POSE_COLUMNS, PhysicsParams, body_contacts, pose_at_rest, settle
from stages.tasks.placement_features import placement_features
from stages.tasks.settings import PlacementTaskParams, RenderSettings, TrainSettings

CUBOID_RGBA = (0.6, 0.6, 0.6, 1.0)


class CuboidPlacementParams(PlacementTaskParams):
    """``tasks.cuboid_placement`` in ``params.yaml`` (metres, radians).

    Its images lose the ground plane (SPEC A5); its own model is the segmenter, which learns
    the mode of every cuboid's pixels (``cuboid_placement_single``: a classifier).
    """

    episodes: int = Field(10_000, ge=1, le=10_000_000, description="episodes to simulate")
    nominal_container: NominalContainer = NominalContainer()
    container_scale: FloatRange(1e-3, 100.0) = (0.7, 1.3)  # per-axis scale factor range
    ground_half_extent_m: float = Field(2.0, ge=0.0, le=100.0, description="container x, y ~ U[-e, e]")
    n_objects: IntRange(1, 16) = (1, 5)
    object_size_m: FloatRange(1e-3, 5.0) = (0.1, 0.3)
    drop_offset_widths: float = Field(2.0, ge=0.0, le=100.0, description="offset ~ U[-k W, k W]^2 with this k")
    orientation_rad: FloatRange(-2 * math.pi, 2 * math.pi) = (0.0, math.pi)
    release_clearance_m: float = Field(0.05, ge=0.0, le=10.0, description="bounding sphere gap above the rim")
    render: RenderSettings = RenderSettings(plane_removal=True)
    train: TrainSettings = TrainSettings(model="unet_small", epochs=6)


def _model_xml(container: Container, sizes: np.ndarray, physics: PhysicsParams) -> str:
    f = physics.friction
    bodies = "".join(
        f'<body name="o{i}"><freejoint/><geom name="o{i}/box" type="box" size="{s[0] / 2} {s[1] / 2} {s[2] / 2}" '
        f'density="{physics.density_kg_m3}" friction="{f} 0.005 0.0001"/></body>'
        for i, s in enumerate(sizes)
    )
    ground_rgba = " ".join(map(str, GROUND_RGBA))
    return (
        f'<mujoco model="cuboid_placement"><option timestep="{physics.timestep_s}" integrator="{physics.integrator}"/>'
        '<visual><headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/></visual>'
        f'<worldbody><light pos="{container.x_m} {container.y_m} 4" dir="0 0 -1" directional="true"/>'
        f'<geom name="ground" type="plane" size="50 50 0.1" friction="{f} 0.005 0.0001" rgba="{ground_rgba}"/>'
        f"{container.mjcf(f)}{bodies}</worldbody></mujoco>"
    )


def _rectify_overlaps(model: mujoco.MjModel, data: mujoco.MjData, qpos_adr: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Lift cuboids until no two overlap at release; returns the lift added to each (m)."""
    object_of_geom = {model.geom(f"o{i}/box").id: i for i in range(len(radii))}
    lifted = np.zeros(len(radii))
    for _ in range(4 * len(radii)):
        mujoco.mj_forward(model, data)
        pairs = sorted(
            (min(object_of_geom[g1], object_of_geom[g2]), max(object_of_geom[g1], object_of_geom[g2]))
            for g1, g2 in ((int(c.geom1), int(c.geom2)) for c in data.contact[: data.ncon])
            if g1 in object_of_geom and g2 in object_of_geom
        )
        if not pairs:
            return lifted
        lower, upper = pairs[0]
        z_lower, z_upper = data.qpos[qpos_adr[lower] + 2], data.qpos[qpos_adr[upper] + 2]
        target = z_lower + radii[lower] + radii[upper] + 1e-3
        if target > z_upper:
            lifted[upper] += target - z_upper
            data.qpos[qpos_adr[upper] + 2] = target
    raise RuntimeError("overlaps at release could not be rectified")


@dataclass(frozen=True)
class CuboidScene:
    """One sampled episode before release (metres, radians, world axes).

    ``sizes`` (n, 3) are full side lengths, ``offsets`` (n, 2) drop offsets from the
    container centre along world x and y, ``euler`` (n, 3) extrinsic x-y-z release angles.
    """

    container: Container
    scale: np.ndarray
    sizes: np.ndarray
    offsets: np.ndarray
    euler: np.ndarray
    release_clearance_m: float


def sample_scene(p: CuboidPlacementParams, rng: np.random.Generator) -> CuboidScene:
    """Draw one scene from ``rng`` in a fixed order (SPEC A1)."""
    container, scale = sample_container(p, rng)
    n = int(rng.integers(p.n_objects[0], p.n_objects[1] + 1))
    sizes = rng.uniform(*p.object_size_m, size=(n, 3))
    half_range = p.drop_offset_widths * p.nominal_container.inner_x_m
    offsets = rng.uniform(-half_range, half_range, size=(n, 2))
    euler = rng.uniform(*p.orientation_rad, size=(n, 3))
    return CuboidScene(container, scale, sizes, offsets, euler, p.release_clearance_m)


def drawn_placements(p: CuboidPlacementParams, rng: np.random.Generator) -> dict[int, dict[str, float]]:
    """The drawn values of every cuboid of the episode ``rng`` starts (``Task.drawn_placements``):
    container scale, cuboid count, sides (m), drop offset in the container's axes, release angles (rad)."""
    scene = sample_scene(p, rng)
    shared = {**drawn_container(scene.scale), "n_objects": float(len(scene.sizes))}
    return {i: {**shared, "size_x_m": float(size[0]), "size_y_m": float(size[1]), "size_z_m": float(size[2]),
                **drawn_offset(scene.container, scene.offsets[i]),
                "drop_roll_rad": float(euler[0]), "drop_pitch_rad": float(euler[1]), "drop_yaw_rad": float(euler[2])}
            for i, (size, euler) in enumerate(zip(scene.sizes, scene.euler))}


def simulate_cuboid_episode(
    p: CuboidPlacementParams, physics: PhysicsParams, episode: int, rng: np.random.Generator
) -> EpisodeResult:
    """Sample, build, release and settle one cuboid placement episode."""
    return simulate_scene(sample_scene(p, rng), physics, episode)


def simulate_scene(scene: CuboidScene, physics: PhysicsParams, episode: int = 0) -> EpisodeResult:
    """Release a scene's cuboids, rectify overlaps, settle, and tabulate the outcome."""
    container, scale, sizes, offsets, euler = scene.container, scene.scale, scene.sizes, scene.offsets, scene.euler
    n = len(sizes)
    model = mujoco.MjModel.from_xml_string(_model_xml(container, sizes, physics))
    data = mujoco.MjData(model)
    body_ids = [model.body(f"o{i}").id for i in range(n)]
    qpos_adr = np.array([model.jnt_qposadr[model.body_jntadr[b]] for b in body_ids])
    radii = np.linalg.norm(sizes, axis=1) / 2
    for i in range(n):
        a = qpos_adr[i]
        data.qpos[a : a + 3] = (container.x_m + offsets[i, 0], container.y_m + offsets[i, 1],
                                container.rim_z_m + radii[i] + scene.release_clearance_m)
        mujoco.mju_euler2Quat(data.qpos[a + 3 : a + 7], euler[i], "XYZ")
    lifted = _rectify_overlaps(model, data, qpos_adr, radii)
    drop_z = np.array([data.qpos[a + 2] for a in qpos_adr])
    fall_s = math.sqrt(2 * max(drop_z.max(), 1e-3) / 9.81)
    outcome = settle(model, data, body_ids, physics, min_time_s=fall_s)
    touches = _touches(model, data, n)

    ok = outcome.status != "diverged"
    final = data.qpos if ok else np.full_like(data.qpos, np.nan)
    episode_row = {
        "episode": episode, "status": outcome.status, "settle_time_s": outcome.time_s,
        "sim_steps": outcome.steps, "n_objects": n,
        "container_x_m": container.x_m, "container_y_m": container.y_m, "container_yaw_rad": container.yaw_rad,
        "container_scale_x": scale[0], "container_scale_y": scale[1], "container_scale_z": scale[2],
        "container_inner_x_m": container.inner_x_m, "container_inner_y_m": container.inner_y_m,
        "container_height_m": container.height_m, "container_floor_z_m": container.floor_z_m,
        "wall_thickness_m": container.wall_m,
    }
    object_rows = []
    for i in range(n):
        a, v = qpos_adr[i], model.jnt_dofadr[model.body_jntadr[body_ids[i]]]
        object_rows.append({
            "episode": episode, "object": i,
            "size_x_m": sizes[i, 0], "size_y_m": sizes[i, 1], "size_z_m": sizes[i, 2],
            "mass_kg": float(model.body_mass[body_ids[i]]),
            "drop_offset_x_m": offsets[i, 0], "drop_offset_y_m": offsets[i, 1], "drop_z_m": drop_z[i],
            "drop_roll_rad": euler[i, 0], "drop_pitch_rad": euler[i, 1], "drop_yaw_rad": euler[i, 2],
            "rectified_lift_m": lifted[i],
            "final_x_m": final[a], "final_y_m": final[a + 1], "final_z_m": final[a + 2],
            "final_qw": final[a + 3], "final_qx": final[a + 4], "final_qy": final[a + 5], "final_qz": final[a + 6],
            "final_speed_m_s": float(np.linalg.norm(data.qvel[v : v + 3])) if ok else math.nan,
            "final_angular_speed_rad_s": float(np.linalg.norm(data.qvel[v + 3 : v + 6])) if ok else math.nan,
            "container_contacts": len(touches[i]["container"]), "object_contacts": len(touches[i]["objects"]),
            "ground_contact": touches[i]["ground"],
        })
    frame = f"e{episode}"
    scene = container.scene_boxes(f"{frame}/container") + [
        SceneBox(f"{frame}/o{i}", f"{frame}/o{i}", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), tuple(sizes[i]), CUBOID_RGBA)
        for i in range(n)
    ]
    return EpisodeResult(
        episode_row, object_rows, outcome.times_s, outcome.poses, scene,
        {f"{frame}/container": ((container.x_m, container.y_m, 0.0), container.quaternion_wxyz())},
    )


def _final_xml(episode: dict, objects: list[dict], physics: PhysicsParams) -> str:
    container = Container(
        episode["container_x_m"], episode["container_y_m"], episode["container_yaw_rad"],
        episode["container_inner_x_m"], episode["container_inner_y_m"], episode["container_height_m"],
        episode["wall_thickness_m"],
    )
    sizes = np.array([[o["size_x_m"], o["size_y_m"], o["size_z_m"]] for o in objects])
    return _model_xml(container, sizes, physics)


def final_scene(episode: dict, objects: list[dict], physics: PhysicsParams) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The MuJoCo scene of an episode at rest, rebuilt from its table rows (for rendering).

    Args:
        episode: a row of the episodes table (``placement.episodes``).
        objects: that episode's rows of the objects table, in object order.
    """
    model = mujoco.MjModel.from_xml_string(_final_xml(episode, objects, physics))
    data = mujoco.MjData(model)
    pose_at_rest(model, data, objects)
    return model, data


def final_spec(episode: dict, objects: list[dict], physics: PhysicsParams) -> mujoco.MjSpec:
    """The scene :func:`final_scene` compiles, as an :class:`mujoco.MjSpec` (objects not yet posed)."""
    return mujoco.MjSpec.from_string(_final_xml(episode, objects, physics))


def rest_rows(model: mujoco.MjModel, data: mujoco.MjData, objects: list[dict]) -> list[dict]:
    """The object rows of a :func:`final_scene` model as it now is (``final_*`` poses, speeds and
    contacts, tabulated as :func:`simulate_scene` does; the other columns kept)."""
    touches = _touches(model, data, len(objects))
    rows = []
    for i, row in enumerate(objects):
        joint = model.body_jntadr[model.body(f"o{i}").id]
        a, v = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
        rows.append({
            **row, **{key: float(data.qpos[a + j]) for j, key in enumerate(FINAL_POSE_COLUMNS)},
            "final_speed_m_s": float(np.linalg.norm(data.qvel[v : v + 3])),
            "final_angular_speed_rad_s": float(np.linalg.norm(data.qvel[v + 3 : v + 6])),
            "container_contacts": len(touches[i]["container"]), "object_contacts": len(touches[i]["objects"]),
            "ground_contact": touches[i]["ground"],
        })
    return rows


def _touches(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> list[dict]:
    """Per object: container parts touched, other objects touched, ground touched."""
    object_of_geom = {model.geom(f"o{i}/box").id: i for i in range(n)}
    part_of_geom = {model.geom(f"container/{part}").id: part for part in CONTAINER_PARTS}
    ground = model.geom("ground").id
    touches = [{"container": set(), "objects": set(), "ground": False} for _ in range(n)]
    for g1, g2 in body_contacts(model, data):
        for a, b in ((g1, g2), (g2, g1)):
            if a not in object_of_geom:
                continue
            record = touches[object_of_geom[a]]
            if b in object_of_geom:
                record["objects"].add(object_of_geom[b])
            elif b in part_of_geom:
                record["container"].add(part_of_geom[b])
            elif b == ground:
                record["ground"] = True
    return touches


def _make_cuboid_task(name: str, doc: str, **defaults) -> Task:
    return Task(
        name=name, params_model=CuboidPlacementParams, episode_schema=EPISODES_V1, object_schema=OBJECTS_V1,
        trajectory_profile=TRAJECTORY_V1, features_schema=FEATURES_V1,
        simulate_episode=simulate_cuboid_episode, extract_features=placement_features, final_scene=final_scene,
        mode_features=CLUSTER_FEATURES, feature_words=FEATURE_WORDS, doc=doc, defaults=defaults,
        final_spec=final_spec, rest_rows=rest_rows, drawn_placements=drawn_placements,
    )


TASKS.add("cuboid_placement", _make_cuboid_task("cuboid_placement", "1 to 5 cuboids dropped towards a container (SPEC A1)"))
TASKS.add("cuboid_placement_single", _make_cuboid_task(
    "cuboid_placement_single", "one cuboid dropped towards a container", episodes=5000, n_objects=(1, 1),
    train={"model": "cnn_small", "epochs": 12}))

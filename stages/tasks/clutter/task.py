"""Placement within clutter (SPEC A2, thesis sec. 4.5): a mustard bottle released into a cluttered bin.

Sampling, in this order, from the episode's generator (every range is in ``params.yaml``
under ``tasks.clutter_placement``):

- the bin (``assets/ycb/bin_open_box``: inner 0.38 x 0.28 x 0.14 m, walls 0.01 m) scaled
  per axis ``~ U([0.7, 1.3]^3)``; its pose uniform in SE(2) as in SPEC A1;
- ``n ~ U{2..5}`` clutter objects, drawn *without replacement* from ``clutter_assets``
  (the YCB set holds one of each object); each released at an offset of its centroid from
  the bin centre ``U([-c W, c W]^2)`` (world axes; ``W`` the nominal bin's inner x, 0.38 m,
  as SPEC A1's nominal width), roll, pitch, yaw ``U([0, pi]^3)``, its bounding sphere
  ``clutter_release_clearance_m`` above the rim;
- the manipuland (``006_mustard_bottle``): a centroid offset ``U([-k W, k W]^2)`` and roll,
  pitch, yaw ``U([0, pi]^3)``.

The clutter falls first and settles (at most ``clutter_settle_s``, then the bottle is
released whether or not it rests); overlaps between clutter objects at release are
removed by lifting each later one just clear of those before it, so the clutter falls
as a heap onto the middle of the bin and spreads from there, some of it over the rim.
Then the bottle is released with its bounding sphere ``release_clearance_m`` above both
the rim and the settled clutter, and everything settles
(:func:`stages.tasks.physics.settle`).

Outcomes: success, the centroid outside the bin in XY, the centroid held above the rim
(on clutter or the rim), or a timeout (objects still rocking or rolling at the time
limit; contacts have no rolling friction, as in the cuboid task). The defaults' mix is in
docs/tasks.md and docs/performance.md (``benchmarks/clutter_speed.py``).

Speed (a documented choice). Compiling a model per episode costs more than simulating
it, so each worker process compiles one *pool* model per parameter set
(:class:`PoolScene`, cached): the bin, the ground and one free body per asset (the
manipuland and every clutter asset). An episode switches on the bodies it uses and parks
the others far away, gravity compensated and with collisions off; the bin's scale and
pose are written into the model's geom sizes and body poses. Each episode starts from
``mj_resetData`` and sets every field it varies, so its bytes do not depend on the
episodes run before it in the process. The YCB collision defaults (``solref`` 4 ms) assume
a 2 ms step; at the shared 5 ms step every geom gets a contact time constant of two
steps (MuJoCo's stability rule) instead of a four times smaller step. Clutter of kind
``box`` collides as its oriented bounding box (``box_primitives``): box contacts are
cheaper than hull-hull ones and rest sooner on flat faces. The many-hull bowl and mug cost
more per step while present; clutter is drawn without replacement, so there is at most one
of each. ``sleep_tolerance_m_s`` (0.01 m/s by default, half the rest speed) lets MuJoCo
freeze the settled clutter while the bottle falls (:mod:`stages.tasks.physics`, "island
sleeping"), with the same outcome mix. What each of these saves: docs/performance.md.

Object ``i`` of an episode is the body ``o<i>`` in :func:`final_scene` (the manipuland is
``o0``), its geoms ``o<i>/cNN`` (the asset's convex parts) or ``o<i>/box``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from schemas.clutter import (
    CLUTTER_CLUSTER_FEATURES,
    CLUTTER_EPISODES_V1,
    CLUTTER_FEATURE_WORDS,
    CLUTTER_FEATURES_V1,
    CLUTTER_OBJECTS_V2,
    CLUTTER_TRAJECTORY,
)
from stages.tasks.base import TASKS, EpisodeResult, SceneBox, Task
from stages.tasks.clutter.features import clutter_features
from stages.tasks.clutter.models import (
    CLUTTER_RGBA,
    MANIPULAND_RGBA,
    PoolScene,
    final_scene,
    final_spec,
    pool_scene,
    scene_shapes,
)
from stages.tasks.clutter.render import render_scene
from stages.tasks.clutter.scene import ClutterPlacementParams, ClutterScene, sample_scene
from stages.tasks.container import CONTAINER_PARTS, drawn_container, drawn_offset
from stages.tasks.physics import POSE_KEYS, PhysicsParams, rows_before_release, settle
from stages.tasks.ycb import shipped_assets

SUPPORT_MIN_NORMAL_Z = 0.5  # a contact holds an object up when its normal is within 60 deg of up
RECTIFY_GAP_M = 0.005  # each lift of an overlapping body at release adds this to its penetration
MAX_RECTIFY_LIFTS = 200


# --- the episode ---------------------------------------------------------------------


def _euler_quat(euler: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_euler2Quat(quat, euler, "XYZ")
    return quat


def _overlap_depth(pool: PoolScene, k: int) -> float:
    """Deepest penetration (m, > 0) of pool body ``k`` into the bodies MuJoCo may collide it with; 0 when clear."""
    m, d = pool.model, pool.data
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    if d.ncon == 0:
        return 0.0
    return max(-float(d.contact.dist.min()), 1e-4)


def _rectify_overlaps(pool: PoolScene, order: list[int]) -> np.ndarray:
    """Lift each released pool body, in ``order``, until it overlaps none before it; returns the lifts (m).

    Overlaps come from MuJoCo's collision pass, restricted to the pairs of the body and
    those before it. A body goes up by its deepest penetration plus ``RECTIFY_GAP_M`` at a
    time, so it ends just above the bodies below: the clutter falls a short way and piles
    up rather than raining down from bounding-sphere heights.
    """
    lifted = np.zeros(len(order))
    for j, k in enumerate(order[1:], start=1):
        a = pool.qpos_adr[k] + 2
        with pool.colliding_only(k, order[:j]):
            for _ in range(MAX_RECTIFY_LIFTS):
                depth = _overlap_depth(pool, k)
                if depth == 0.0:
                    break
                pool.data.qpos[a] += depth + RECTIFY_GAP_M
                lifted[j] += depth + RECTIFY_GAP_M
            else:
                raise RuntimeError("overlaps at release could not be rectified")
    return lifted


@dataclass
class _Phase:
    status: str
    time_s: float
    steps: int
    times_s: np.ndarray
    poses: np.ndarray  # (T, n_objects, 7), object order


def _settle_clutter(pool: PoolScene, scene: ClutterScene, p: ClutterPlacementParams, physics: PhysicsParams,
                    ) -> tuple[_Phase, np.ndarray, np.ndarray]:
    """Release and settle the clutter; returns the phase, release centroid z and lifts per clutter object."""
    container = scene.container
    ks = [1 + i for i in scene.clutter]  # pool index of each clutter object
    for i, k in enumerate(ks):
        z = container.rim_z_m + pool.shapes[k].radius_m + p.clutter_release_clearance_m
        centroid = np.array([container.x_m + scene.offsets[i + 1, 0], container.y_m + scene.offsets[i + 1, 1], z])
        pool.place(k, centroid, _euler_quat(scene.euler[i + 1]))
    lifted = _rectify_overlaps(pool, ks) if ks else np.zeros(0)
    mujoco.mj_kinematics(pool.model, pool.data)
    drop_z = np.array([pool.centroid(k)[2] for k in ks])
    if not ks:
        return _Phase("ok", 0.0, 0, np.zeros(1), np.zeros((1, 0, 7))), drop_z, lifted
    fall_s = math.sqrt(2 * max(float(drop_z.max()), 1e-3) / 9.81)
    rules = physics.model_copy(update={"time_limit_s": max(p.clutter_settle_s, fall_s)})
    out = settle(pool.model, pool.data, [pool.bodies[k] for k in ks], rules, min_time_s=fall_s)
    return _Phase(out.status, out.time_s, out.steps, out.times_s, out.poses), drop_z, lifted


def _release_manipuland(pool: PoolScene, scene: ClutterScene, p: ClutterPlacementParams, clutter_top: float) -> float:
    """Put the manipuland (pool body 0) at its release pose; returns its centroid's release z."""
    container = scene.container
    z = max(container.rim_z_m, clutter_top) + p.release_clearance_m + pool.shapes[0].radius_m
    centroid = np.array([container.x_m + scene.offsets[0, 0], container.y_m + scene.offsets[0, 1], z])
    pool.place(0, centroid, _euler_quat(scene.euler[0]))
    pool.activate(0, True)
    return z


def simulate_clutter_episode(
    p: ClutterPlacementParams, physics: PhysicsParams, episode: int, rng: np.random.Generator
) -> EpisodeResult:
    """Sample, release the clutter, settle, release the bottle, settle, and tabulate."""
    scene = sample_scene(p, rng)
    return simulate_scene(p, physics, scene, episode)


def drawn_placements(p: ClutterPlacementParams, rng: np.random.Generator) -> dict[int, dict[str, float]]:
    """The drawn values of the episode ``rng`` starts, for its judged placement, the manipuland
    (object 0; ``Task.drawn_placements``): bin scale, clutter count and which objects, the
    bottle's drop offset in the bin's axes and its release angles (rad)."""
    scene = sample_scene(p, rng)
    present = {f"clutter_{name}": float(i in scene.clutter) for i, name in enumerate(p.clutter_assets)}
    return {0: {**drawn_container(scene.scale), "n_clutter": float(len(scene.clutter)), **present,
                **drawn_offset(scene.container, scene.offsets[0]), "drop_roll_rad": float(scene.euler[0, 0]),
                "drop_pitch_rad": float(scene.euler[0, 1]), "drop_yaw_rad": float(scene.euler[0, 2])}}


def simulate_scene(p: ClutterPlacementParams, physics: PhysicsParams, scene: ClutterScene, episode: int = 0,
                   ) -> EpisodeResult:
    """Run one sampled scene in this process's pool model (see :func:`sample_scene`)."""
    pool = pool_scene(p, physics)
    ks = [0, *(1 + i for i in scene.clutter)]  # pool index of object i
    pool.reset(scene.container, ks[1:])
    clutter, clutter_drop_z, clutter_lift = _settle_clutter(pool, scene, p, physics)
    m, d = pool.model, pool.data
    if clutter.status in ("diverged", "left_world"):  # no bottle released: the episode ends here
        parked = d.qpos[pool.qpos_adr[0] : pool.qpos_adr[0] + 7].copy()
        return _tabulate(pool, scene, episode, ks, clutter, None, parked, np.full(len(ks), math.nan), clutter_lift,
                         math.nan)
    mujoco.mj_kinematics(m, d)
    clutter_top = max((pool.top_z(k) for k in ks[1:]), default=0.0)
    release_z = _release_manipuland(pool, scene, p, clutter_top)
    release_pose = d.qpos[pool.qpos_adr[0] : pool.qpos_adr[0] + 7].copy()
    drop_z = np.concatenate([[release_z], clutter_drop_z])
    start = d.time
    fall_s = math.sqrt(2 * max(release_z, 1e-3) / 9.81)
    out = settle(m, d, [pool.bodies[k] for k in ks], physics, min_time_s=start + fall_s)
    final = _Phase(out.status, out.time_s, out.steps, out.times_s, out.poses)
    return _tabulate(pool, scene, episode, ks, clutter, final, release_pose, drop_z, clutter_lift, clutter_top)


def _trajectory(clutter: _Phase, final: _Phase | None, release_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both phases as one trajectory (T, n_objects, 7); the bottle waits at its release pose first."""
    waiting = np.broadcast_to(release_pose, (len(clutter.times_s), 1, 7))
    times = clutter.times_s
    poses = np.concatenate([waiting, clutter.poses], axis=1)
    if final is None:
        return times, poses
    # settle() starts its record at t = 0; the phase really starts where the clutter ended.
    return np.concatenate([times, final.times_s[1:]]), np.concatenate([poses, final.poses[1:]])


def _tabulate(pool: PoolScene, scene: ClutterScene, episode: int, ks: list[int], clutter: _Phase,
              final: _Phase | None, release_pose: np.ndarray, drop_z: np.ndarray, clutter_lift: np.ndarray,
              clutter_top: float) -> EpisodeResult:
    """The episode's rows, trajectory and drawing; ``final`` is None when the clutter phase broke."""
    container = scene.container
    last = final or clutter
    valid = final is not None and final.status != "diverged"
    times, poses = _trajectory(clutter, final, release_pose)
    episode_row = {
        "episode": episode, "status": last.status, "settle_time_s": last.time_s,
        "sim_steps": clutter.steps + (final.steps if final else 0), "n_objects": len(ks),
        "container_x_m": container.x_m, "container_y_m": container.y_m, "container_yaw_rad": container.yaw_rad,
        "container_scale_x": scene.scale[0], "container_scale_y": scene.scale[1], "container_scale_z": scene.scale[2],
        "container_inner_x_m": container.inner_x_m, "container_inner_y_m": container.inner_y_m,
        "container_height_m": container.height_m, "container_floor_z_m": container.floor_z_m,
        "wall_thickness_m": container.wall_m,
        "assets_dir": pool.assets_dir, "n_clutter": len(ks) - 1,
        "clutter_status": clutter.status, "clutter_settle_time_s": clutter.time_s,
        "clutter_top_z_m": clutter_top,
    }
    touches = _touches(pool, ks) if valid else [None] * len(ks)
    lifts = np.concatenate([[0.0], clutter_lift])
    # The scene a camera sees just before the placement: the clutter at the bottle's release.
    before = np.full((len(ks), 7), math.nan)
    if final is not None:
        before[1:] = clutter.poses[-1]
    object_rows = [
        _object_row(pool, scene, episode, i, k, drop_z[i], lifts[i], touches[i], valid, before[i])
        for i, k in enumerate(ks)
    ]
    frame = f"e{episode}"
    boxes = container.scene_boxes(f"{frame}/container") + [
        SceneBox(f"{frame}/o{i}", f"{frame}/o{i}", tuple(pool.shapes[k].asset.box_pos_m),
                 tuple(pool.shapes[k].asset.box_quat_wxyz), tuple(2 * pool.shapes[k].asset.box_half_extents_m),
                 MANIPULAND_RGBA if i == 0 else CLUTTER_RGBA)
        for i, k in enumerate(ks)
    ]
    return EpisodeResult(episode_row, object_rows, times, poses, boxes,
                         {f"{frame}/container": ((container.x_m, container.y_m, 0.0), container.quaternion_wxyz())})


def _object_row(pool: PoolScene, scene: ClutterScene, episode: int, i: int, k: int, drop_z: float, lift: float,
                touch: dict | None, valid: bool, before: np.ndarray) -> dict:
    asset = pool.shapes[k].asset
    a, v = pool.qpos_adr[k], pool.qvel_adr[k]
    final = pool.data.qpos[a : a + 7] if valid else np.full(7, math.nan)
    touch = touch or {"container": set(), "objects": set(), "ground": False, "supports": set()}
    return {
        "episode": episode, "object": i, "asset": asset.name, "role": "manipuland" if i == 0 else "clutter",
        "collision": pool.shapes[k].collision,
        "mass_kg": float(pool.model.body_mass[pool.bodies[k]]),
        "centroid_x_m": asset.centroid_m[0], "centroid_y_m": asset.centroid_m[1], "centroid_z_m": asset.centroid_m[2],
        "drop_offset_x_m": scene.offsets[i, 0], "drop_offset_y_m": scene.offsets[i, 1], "drop_z_m": drop_z,
        "drop_roll_rad": scene.euler[i, 0], "drop_pitch_rad": scene.euler[i, 1], "drop_yaw_rad": scene.euler[i, 2],
        "rectified_lift_m": lift,
        **{f"before_{key}": float(value) for key, value in zip(POSE_KEYS, before)},
        **{f"final_{key}": float(value) for key, value in zip(POSE_KEYS, final)},
        "final_speed_m_s": float(np.linalg.norm(pool.data.qvel[v : v + 3])) if valid else math.nan,
        "final_angular_speed_rad_s": float(np.linalg.norm(pool.data.qvel[v + 3 : v + 6])) if valid else math.nan,
        "container_contacts": len(touch["container"]), "object_contacts": len(touch["objects"]),
        "ground_contact": touch["ground"],
        **{f"supported_by_{s}": s in touch["supports"] for s in ("floor", "wall", "object", "ground")},
    }


def _touches(pool: PoolScene, ks: list[int]) -> list[dict]:
    """:func:`touches` of the pool's bodies ``ks`` (in object order)."""
    return touches(pool.model, pool.data, [pool.bodies[k] for k in ks], pool.part_geoms, pool.ground)


def touches(m: mujoco.MjModel, d: mujoco.MjData, bodies: list[int], part_geoms: list[int], ground: int) -> list[dict]:
    """Per object (body ``bodies[i]``): container parts, other objects and ground touched, and what holds it up.

    ``part_geoms`` are the container's geoms in :data:`CONTAINER_PARTS` order, ``ground``
    the ground plane's geom. A touch is a contact within 1 mm (as
    :func:`stages.tasks.physics.body_contacts`); it *supports* an object when the contact
    normal, pointing into that object, is within 60 degrees of up.
    """
    object_of_body = {b: i for i, b in enumerate(bodies)}
    part_of_geom = dict(zip(part_geoms, CONTAINER_PARTS))
    found = [{"container": set(), "objects": set(), "ground": False, "supports": set()} for _ in bodies]
    for contact in d.contact[: d.ncon]:
        if contact.dist > 1e-3:
            continue
        g1, g2 = int(contact.geom1), int(contact.geom2)
        normal_z = float(contact.frame[2])  # the normal points from geom1 to geom2
        for a, b, up in ((g1, g2, -normal_z), (g2, g1, normal_z)):
            i = object_of_body.get(int(m.geom_bodyid[a]))
            if i is None:
                continue
            record, other = found[i], object_of_body.get(int(m.geom_bodyid[b]))
            supports = up >= SUPPORT_MIN_NORMAL_Z
            if other is not None and other != i:
                record["objects"].add(other)
                kind = "object"
            elif b in part_of_geom:
                record["container"].add(part_of_geom[b])
                kind = "floor" if part_of_geom[b] == "floor" else "wall"
            elif b == ground:
                record["ground"] = True
                kind = "ground"
            else:
                continue
            if supports:
                record["supports"].add(kind)
    return found


def rest_rows(model: mujoco.MjModel, data: mujoco.MjData, objects: list[dict]) -> list[dict]:
    """The object rows of a :func:`final_scene` model as it now is (``final_*`` poses, speeds,
    contacts and supports, tabulated as an episode's end is; the other columns kept)."""
    bodies = [model.body(f"o{i}").id for i in range(len(objects))]
    found = touches(model, data, bodies, [model.geom(f"container/{part}").id for part in CONTAINER_PARTS],
                    model.geom("ground").id)
    rows = []
    for row, body, touch in zip(objects, bodies, found):
        joint = model.body_jntadr[body]
        a, v = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
        rows.append({
            **row, **{f"final_{key}": float(value) for key, value in zip(POSE_KEYS, data.qpos[a : a + 7])},
            "final_speed_m_s": float(np.linalg.norm(data.qvel[v : v + 3])),
            "final_angular_speed_rad_s": float(np.linalg.norm(data.qvel[v + 3 : v + 6])),
            "container_contacts": len(touch["container"]), "object_contacts": len(touch["objects"]),
            "ground_contact": touch["ground"],
            **{f"supported_by_{s}": s in touch["supports"] for s in ("floor", "wall", "object", "ground")},
        })
    return rows


def release_point(episode: dict, objects: list[dict]) -> tuple[float, float, float]:
    """Where the gripper lets go of the bottle: its sampled release position (world, metres)."""
    bottle = next(o for o in objects if o["role"] == "manipuland")
    return (episode["container_x_m"] + bottle["drop_offset_x_m"], episode["container_y_m"] + bottle["drop_offset_y_m"],
            bottle["drop_z_m"])


TASKS.add("clutter_placement", Task(
    name="clutter_placement", params_model=ClutterPlacementParams, episode_schema=CLUTTER_EPISODES_V1,
    object_schema=CLUTTER_OBJECTS_V2, trajectory_profile=CLUTTER_TRAJECTORY, features_schema=CLUTTER_FEATURES_V1,
    simulate_episode=simulate_clutter_episode, extract_features=clutter_features, final_scene=final_scene,
    mode_features=CLUTTER_CLUSTER_FEATURES, feature_words=CLUTTER_FEATURE_WORDS,
    doc="a mustard bottle released into a bin holding 2 to 5 YCB objects (SPEC A2)", preflight=scene_shapes,
    files=shipped_assets,
    # The camera also sees the bin before the placement: the clutter settled, the bottle not yet there.
    scene_before_release=functools.partial(rows_before_release, prefix="before", released_role="manipuland"),
    release_point=release_point,
    render_scene=render_scene,  # final_scene's geometry from models compiled once per process
    final_spec=final_spec, rest_rows=rest_rows, drawn_placements=drawn_placements,
))

"""Stacking of YCB boxes (SPEC A3, thesis sec. 4.6): one more box released onto a settled stack.

Sampling, in this order, from the episode's generator (every range is in ``params.yaml``
under ``tasks.stacking``; metres, radians):

- ``n_stack ~ U{n_stack}`` stack members, each of a type ``~ U(stack_box_types)``, then the
  placed box's type ``~ U(placed_box_types)``;
- the face every box stands on, ``~ face_weights`` over (flat: largest face down, side:
  middle face down, upright: smallest face down), stack members and placed box alike; a
  stack member whose sampled face is narrower than ``min_stance_ratio`` times the height
  it gives lies flat instead (thin boxes on edge topple under the boxes above);
- the stack base pose uniform in SE(2): x, y ~ U[-e, e] (``ground_half_extent_m``), yaw ~ U[-pi, pi);
- per member above the base: a centre offset from its support's centre of
  ``U(member_offset_fraction)`` times the support's top-face half extent along each of
  the support's two horizontal axes, and a yaw step ``~ U(member_yaw_rad)``;
- the release of the placed box: an offset from the top member's settled centre of
  ``U(release_offset_fraction)`` times the top face's half extents, per axis, a yaw
  relative to the top member ``~ U(release_yaw_rad)``, roll and pitch ``~ U(release_tilt_rad)``
  (extrinsic, after the yaw), a gap ``~ U(release_clearance_m)`` between its lowest corner
  and the stack's top, and a release velocity: down ``~ U(release_down_speed_m_s)`` and
  sideways ``~ U(release_side_speed_m_s)`` in a direction ``~ U[-pi, pi)``, the residual
  motion of a hurried gripper.

The stack is built without overlap (each member's bottom face on its support's top face;
the boxes are flat, so a member can only touch the one below) and settles; a member that
moves more than ``stack_collapse_m`` meanwhile ends the episode as ``stack_collapsed``
before any release, as does a stack still moving after ``stack_settle_s``
(:data:`schemas.stacking.STACKING_STATUSES`). The placed box, parked
far above meanwhile, is then released and everything settles
(:func:`stages.tasks.physics.settle`).

Every box is its YCB oriented bounding box (``assets/ycb/SOURCES.md`` section 3): one box
geom of the YCB mass in a body whose frame is the mesh frame (:func:`stages.tasks.ycb.add_box_body`),
so faces are exactly flat and collisions cheap. Compiled models are cached per tuple of
box types within a worker process; every episode resets the data and sets the whole state,
so its bytes never depend on what the process ran before.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from schemas.stacking import (
    STACK_CLUSTER_FEATURES,
    STACK_COLLAPSED,
    STACK_EPISODES_V1,
    STACK_FEATURE_WORDS,
    STACK_FEATURES_V1,
    STACK_OBJECTS_V1,
    STACK_OVERLAP,
    STACK_TRAJECTORY_V1,
)
from stages.tasks.base import TASKS, EpisodeResult, SceneBox, Task
from stages.tasks.physics import PhysicsParams, body_contacts, rows_before_release, settle
from stages.tasks.stacking import scene as stack_scene
from stages.tasks.stacking.features import stacking_features
from stages.tasks.stacking.geometry import (
    FACES,
    body_pose,
    face_half,
    half_height,
    quat_matrix,
    release_pose,
    rest_axis_of,
)
from stages.tasks.stacking.models import (
    PLACED_RGBA,
    STACK_RGBA,
    CompiledScene,
    asset_folder,
    asset_from_row,
    compiled_scene,
    final_scene,
    final_spec,
    stacking_assets,
)
from stages.tasks.stacking.scene import StackingParams, StackScene, draw_release, nominal_stack, sample_scene
from stages.tasks.ycb import assets_base, shipped_assets

PARK_Z_M = 1000.0  # the placed box falls freely from here while the stack settles: it never gets near
STACK_MIN_SETTLE_S = 0.05  # contacts need a few steps to carry the stack before rest can be declared
OVERLAP_M = 1e-3  # penetration at build time beyond this is an overlap (exactly touching faces give ~0)
GRAVITY_M_S2 = 9.81


# --- simulation ---------------------------------------------------------------------------


@dataclass
class _Run:
    """The outcome of one episode's simulation, filled phase by phase."""

    status: str = "ok"
    steps: int = 0
    stack_settle_s: float = 0.0
    stack_top_m: float = math.nan
    release: np.ndarray | None = None  # placed box body pose at release (7,)
    times: list = field(default_factory=list)  # per phase: recorded times (T,)
    poses: list = field(default_factory=list)  # per phase: body poses (T, n objects, 7)
    initial: np.ndarray | None = None  # (n + 1, 7) body poses after the stack settled / at release
    initial_com: np.ndarray | None = None  # (n + 1, 3)


def _overlaps(sim: CompiledScene) -> bool:
    """True if two boxes interpenetrate by more than :data:`OVERLAP_M` in the current state."""
    mujoco.mj_forward(sim.model, sim.data)
    contacts = sim.data.contact
    if len(contacts) == 0:
        return False
    between_boxes = (sim.object_of_geom[contacts.geom] >= 0).all(axis=1)
    return bool((between_boxes & (contacts.dist < -OVERLAP_M)).any())


def _stack_top(sim: CompiledScene, n: int) -> float:
    """Highest corner z (m) of the first ``n`` boxes (the stack) in the current state."""
    data, size = sim.data, sim.model.geom_size
    return max(float(data.geom_xpos[g][2]) + half_height(data.geom_xmat[g].reshape(3, 3), size[g])
               for g in sim.geoms[:n])


def _with_placed(poses: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Stack poses (T, n, 7) with the placed box's fixed ``pose`` appended as object n (playback)."""
    return np.concatenate([poses, np.broadcast_to(pose, (len(poses), 1, 7))], axis=1)


def _settle_stack(sim: CompiledScene, scene: StackScene, p: StackingParams, physics: PhysicsParams, run: _Run) -> None:
    """Build the stack, park the placed box far above, settle the stack; a failure sets ``run.status``."""
    n = scene.n_stack
    centres, rotations = nominal_stack(scene)
    for k in range(n):
        sim.set_pose(k, body_pose(scene.assets[k], centres[k], rotations[k]))
    sim.set_pose(n, np.array([*scene.base_xy, PARK_Z_M, 1.0, 0.0, 0.0, 0.0]))
    if _overlaps(sim):
        run.status = STACK_OVERLAP
        run.initial, run.initial_com = sim.poses(), sim.data.xipos[sim.body_ids].copy()
        run.times, run.poses = [np.zeros(1)], [run.initial[None]]
        return
    segment = physics.model_copy(update={"time_limit_s": p.stack_settle_s})
    out = settle(sim.model, sim.data, sim.body_ids[:n], segment, min_time_s=STACK_MIN_SETTLE_S)
    run.steps, run.stack_settle_s = out.steps, out.time_s
    run.times, run.poses = [out.times_s], [out.poses]
    mujoco.mj_forward(sim.model, sim.data)  # geom poses of the final state (settle leaves them a step behind)
    moved = float(np.linalg.norm(sim.data.xipos[sim.body_ids[:n]] - centres, axis=1).max())
    if out.status in ("diverged", "left_world"):
        run.status = out.status
    elif moved > p.stack_collapse_m or out.status == "timeout":  # still moving after stack_settle_s: tipping
        run.status = STACK_COLLAPSED
    else:
        run.stack_top_m = _stack_top(sim, n)
    if run.status != "ok":  # never released: the placed box stays parked in the playback
        run.poses[0] = _with_placed(run.poses[0], sim.poses()[n])


def _release(sim: CompiledScene, scene: StackScene, run: _Run) -> None:
    """Put the placed box at its release pose and velocity above the settled stack."""
    n = scene.n_stack
    run.release = release_pose(scene.assets[n], scene.rest_axes[n], sim.data.xipos[sim.body_ids[n - 1]],
                               scene.yaws()[n - 1], run.stack_top_m, scene.release_offset_m, scene.release_yaw_rad,
                               scene.release_roll_rad, scene.release_pitch_rad, scene.release_clearance_m)
    sim.set_pose(n, run.release)
    sim.data.qvel[sim.qvel_adr[n] : sim.qvel_adr[n] + 6] = (*scene.release_velocity_m_s, 0.0, 0.0, 0.0)
    mujoco.mj_forward(sim.model, sim.data)
    run.initial, run.initial_com = sim.poses(), sim.data.xipos[sim.body_ids].copy()
    run.poses[0] = _with_placed(run.poses[0], run.release)  # it waited at its release pose meanwhile


def _drop(sim: CompiledScene, scene: StackScene, physics: PhysicsParams, run: _Run) -> None:
    """Let the placed box fall onto the stack and everything come to rest."""
    start = sim.data.time
    fall_s = math.sqrt(2.0 * max(scene.release_clearance_m, 1e-3) / GRAVITY_M_S2)
    out = settle(sim.model, sim.data, sim.body_ids, physics, min_time_s=start + fall_s)
    out.times_s[0] = start  # settle counts from 0; this segment follows the stack's
    run.times.append(out.times_s[1:])
    run.poses.append(out.poses[1:])
    run.steps += out.steps
    run.status = out.status


def simulate_scene(scene: StackScene, p: StackingParams, physics: PhysicsParams, episode: int = 0) -> EpisodeResult:
    """Build and settle the stack, release the placed box, settle, and tabulate the outcome.

    ``scene.assets`` must be those of ``p.assets_dir`` (the compiled model is cached by their names).
    """
    names = tuple(a.name for a in scene.assets)
    sim = compiled_scene(asset_folder(p.assets_dir, str(assets_base())), names, physics.timestep_s, physics.integrator,
                    physics.friction, p.contact_solimp, p.sleep_tolerance_m_s)
    mujoco.mj_resetData(sim.model, sim.data)  # nothing of the previous episode survives
    run = _Run()
    _settle_stack(sim, scene, p, physics, run)
    if run.status == "ok":
        _release(sim, scene, run)
        _drop(sim, scene, physics, run)
    return _tabulate(sim, scene, p, run, episode)


def simulate_stacking_episode(p: StackingParams, physics: PhysicsParams, episode: int,
                              rng: np.random.Generator) -> EpisodeResult:
    """Sample and simulate one stacking episode (the task's ``simulate_episode``)."""
    return simulate_scene(sample_scene(p, rng), p, physics, episode)


# --- tables ---------------------------------------------------------------------------------


def _touches(sim: CompiledScene) -> tuple[np.ndarray, list[set[int]]]:
    """:func:`touches` of a compiled scene (its only geom besides the boxes is the ground)."""
    return touches(sim.model, sim.data, sim.object_of_geom, len(sim.body_ids))


def touches(model: mujoco.MjModel, data: mujoco.MjData, object_of_geom: np.ndarray,
            count: int) -> tuple[np.ndarray, list[set[int]]]:
    """Per object: touches the ground, and the set of other objects it touches (current state).

    ``object_of_geom``: the object index of every geom, -1 for the ground, -2 for any other
    geom (not counted: the corrective actions' pusher).
    """
    objects = object_of_geom
    ground = np.zeros(count, dtype=bool)
    others: list[set[int]] = [set() for _ in range(count)]
    for g1, g2 in body_contacts(model, data):
        a, b = objects[g1], objects[g2]
        if a >= 0 and b >= 0:
            others[a].add(int(b))
            others[b].add(int(a))
        elif max(a, b) >= 0 and min(a, b) == -1:
            ground[max(a, b)] = True
    return ground, others


def _pose_dict(prefix: str, pose: np.ndarray, com: np.ndarray) -> dict[str, float]:
    keys = ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")
    row = {f"{prefix}_{k}": float(v) for k, v in zip(keys, pose)}
    row.update({f"{prefix}_com_{a}_m": float(v) for a, v in zip("xyz", com)})
    return row


def _tabulate(sim: CompiledScene, scene: StackScene, p: StackingParams, run: _Run, episode: int) -> EpisodeResult:
    """The episode's row, its object rows and its trajectory."""
    n, data = scene.n_stack, sim.data
    count = n + 1
    valid = run.status not in ("diverged", STACK_OVERLAP)  # a state worth recording (overlap: never simulated)
    nan7, nan3 = np.full(7, math.nan), np.full(3, math.nan)
    if valid:
        mujoco.mj_forward(sim.model, data)  # contacts of the final state
        ground, others = _touches(sim)
    else:
        ground, others = np.zeros(count, dtype=bool), [set() for _ in range(count)]
    yaws = scene.yaws()
    rows = []
    for i, asset in enumerate(scene.assets):
        placed = i == n
        released = not placed or run.release is not None
        keep = valid and released
        a, v = sim.qpos_adr[i], sim.qvel_adr[i]
        rows.append({
            "episode": episode, "object": i, "asset": asset.name, "role": "placed" if placed else "stack", "level": i,
            "rest_axis": scene.rest_axes[i], "mass_kg": float(sim.model.body_mass[sim.body_ids[i]]),
            **{f"box_half_{k}_m": float(h) for k, h in zip("xyz", asset.box_half_extents_m)},
            **{f"box_pos_{k}_m": float(h) for k, h in zip("xyz", asset.box_pos_m)},
            **{f"box_q{k}": float(h) for k, h in zip("wxyz", asset.box_quat_wxyz)},
            "offset_u_m": 0.0 if placed else float(scene.offsets_m[i, 0]),
            "offset_v_m": 0.0 if placed else float(scene.offsets_m[i, 1]),
            "yaw_rad": float(yaws[n - 1] + scene.release_yaw_rad if placed else yaws[i]),
            **_pose_dict("initial", run.initial[i] if released and run.initial is not None else nan7,
                         run.initial_com[i] if released and run.initial_com is not None else nan3),
            **_pose_dict("final", data.qpos[a : a + 7] if keep else nan7,
                         data.xipos[sim.body_ids[i]] if keep else nan3),
            "final_speed_m_s": float(np.linalg.norm(data.qvel[v : v + 3])) if keep else math.nan,
            "final_angular_speed_rad_s": float(np.linalg.norm(data.qvel[v + 3 : v + 6])) if keep else math.nan,
            "ground_contact": bool(keep and ground[i]), "object_contacts": len(others[i]) if keep else 0,
            "support_contact": bool(keep and i > 0 and (i - 1) in others[i]),
        })
    times, poses = np.concatenate(run.times), np.concatenate(run.poses)
    row = _episode_row(scene, p, run, episode, data.time)
    return EpisodeResult(row, rows, times, poses, _scene_boxes(scene, episode))


def _episode_row(scene: StackScene, p: StackingParams, run: _Run, episode: int, time_s: float) -> dict:
    placed = scene.assets[-1]
    placed_height = math.nan
    if run.release is not None:
        r_body = quat_matrix(run.release[3:])
        placed_height = 2 * half_height(r_body @ quat_matrix(placed.box_quat_wxyz), placed.box_half_extents_m)
    return {
        "episode": episode, "status": run.status, "settle_time_s": float(time_s), "sim_steps": run.steps,
        "n_objects": len(scene.assets),
        "container_x_m": scene.base_xy[0], "container_y_m": scene.base_xy[1], "container_yaw_rad": scene.base_yaw_rad,
        "container_scale_x": 1.0, "container_scale_y": 1.0, "container_scale_z": 1.0,
        "container_inner_x_m": p.workspace_m, "container_inner_y_m": p.workspace_m,
        "container_height_m": run.stack_top_m + placed_height if run.release is not None else _nominal_height(scene),
        "container_floor_z_m": 0.0, "wall_thickness_m": 0.0,
        "n_stack": scene.n_stack, "base_x_m": scene.base_xy[0], "base_y_m": scene.base_xy[1],
        "base_yaw_rad": scene.base_yaw_rad, "stack_settle_s": run.stack_settle_s, "stack_height_m": run.stack_top_m,
        "release_offset_u_m": scene.release_offset_m[0], "release_offset_v_m": scene.release_offset_m[1],
        "release_yaw_rad": scene.release_yaw_rad, "release_roll_rad": scene.release_roll_rad,
        "release_pitch_rad": scene.release_pitch_rad, "release_clearance_m": scene.release_clearance_m,
        "release_vx_m_s": scene.release_velocity_m_s[0], "release_vy_m_s": scene.release_velocity_m_s[1],
        "release_vz_m_s": scene.release_velocity_m_s[2],
    }


def _nominal_height(scene: StackScene) -> float:
    """Height (m) of the stack as built plus the placed box on its rest face: the workspace of an unreleased episode."""
    return float(sum(a.box_half_extents_m[r] * 2 for a, r in zip(scene.assets, scene.rest_axes)))


def _scene_boxes(scene: StackScene, episode: int) -> list[SceneBox]:
    frame = f"e{episode}"
    return [
        SceneBox(f"{frame}/o{i}", f"{frame}/o{i}", tuple(map(float, a.box_pos_m)), tuple(map(float, a.box_quat_wxyz)),
                 tuple(float(2 * h) for h in a.box_half_extents_m), PLACED_RGBA if i == scene.n_stack else STACK_RGBA)
        for i, a in enumerate(scene.assets)
    ]


def release_point(episode: dict, objects: list[dict]) -> tuple[float, float, float]:
    """Where the gripper lets go of the placed box: its centre at the release (world, metres)."""
    box = next(o for o in objects if o["role"] == "placed")
    return (box["initial_com_x_m"], box["initial_com_y_m"], box["initial_com_z_m"])


def rest_rows(model: mujoco.MjModel, data: mujoco.MjData, objects: list[dict]) -> list[dict]:
    """The object rows of a :func:`final_scene` model as it now is (``final_*`` poses and
    centres of mass, speeds, ground, object and support contacts, tabulated as an episode's
    end is; the other columns kept)."""
    mujoco.mj_forward(model, data)  # contacts and centres of the current state
    bodies = [model.body(f"o{i}").id for i in range(len(objects))]
    ground_geom = model.geom("ground").id
    object_of_geom = np.array([bodies.index(b) if b in bodies else (-1 if g == ground_geom else -2)
                               for g, b in enumerate(model.geom_bodyid)], dtype=int)
    ground, others = touches(model, data, object_of_geom, len(objects))
    rows = []
    for i, (row, body) in enumerate(zip(objects, bodies)):
        joint = model.body_jntadr[body]
        a, v = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
        rows.append({
            **row, **_pose_dict("final", data.qpos[a : a + 7], data.xipos[body]),
            "final_speed_m_s": float(np.linalg.norm(data.qvel[v : v + 3])),
            "final_angular_speed_rad_s": float(np.linalg.norm(data.qvel[v + 3 : v + 6])),
            "ground_contact": bool(ground[i]), "object_contacts": len(others[i]),
            "support_contact": bool(i > 0 and (i - 1) in others[i]),
        })
    return rows


def release_again(model: mujoco.MjModel, data: mujoco.MjData, objects: list[dict], judged: int, p: StackingParams,
                  rng: np.random.Generator) -> tuple[dict[str, float], float]:
    """Release the placed box (object ``judged``, the last) afresh above the stack as it now is.

    The task's own release perturbation (:func:`stages.tasks.stacking.scene.draw_release`,
    after the face it is held by, ``~ face_weights``): an offset from the top member's
    current centre in its nominal yaw axes, a yaw relative to that yaw, a tilt, a gap
    above the stack's current highest corner, a release velocity. Sets the box's pose and
    velocity in ``data`` (world frame); returns what was drawn (name with unit -> value)
    and the time the box needs to fall through its gap (s).
    """
    if objects[judged]["role"] != "placed" or judged == 0:
        raise ValueError(f"object {judged} is not the placed box of a stack")
    n, asset, top = judged, asset_from_row(objects[judged]), objects[judged - 1]
    weights = np.asarray(p.face_weights) / sum(p.face_weights)
    rest_axis = rest_axis_of(asset, FACES[int(rng.choice(3, p=weights))])
    fraction, yaw, roll, pitch, clearance, velocity = draw_release(p, rng)
    mujoco.mj_forward(model, data)
    stack_top = max(float(data.geom_xpos[g][2]) + half_height(data.geom_xmat[g].reshape(3, 3), model.geom_size[g])
                    for g in (model.geom(f"o{i}/box").id for i in range(n)))
    offset = fraction * face_half(asset_from_row(top), int(top["rest_axis"]))
    pose = release_pose(asset, rest_axis, data.xipos[model.body(f"o{n - 1}").id], float(top["yaw_rad"]), stack_top,
                        offset, yaw, roll, pitch, clearance)
    joint = model.body_jntadr[model.body(f"o{n}").id]
    a, v = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
    data.qpos[a : a + 7] = pose
    data.qvel[v : v + 6] = (*velocity, 0.0, 0.0, 0.0)
    mujoco.mj_forward(model, data)
    sampled = {"rest_axis": float(rest_axis), "offset_u_m": float(offset[0]), "offset_v_m": float(offset[1]),
               "yaw_rad": yaw, "roll_rad": roll, "pitch_rad": pitch, "clearance_m": clearance,
               "release_vx_m_s": float(velocity[0]), "release_vy_m_s": float(velocity[1]),
               "release_vz_m_s": float(velocity[2]), "stack_top_m": stack_top}
    return sampled, math.sqrt(2.0 * max(clearance, 1e-3) / GRAVITY_M_S2)


TASKS.add("stacking", Task(
    name="stacking", params_model=StackingParams, episode_schema=STACK_EPISODES_V1, object_schema=STACK_OBJECTS_V1,
    trajectory_profile=STACK_TRAJECTORY_V1, features_schema=STACK_FEATURES_V1,
    simulate_episode=simulate_stacking_episode, extract_features=stacking_features, final_scene=final_scene,
    mode_features=STACK_CLUSTER_FEATURES, feature_words=STACK_FEATURE_WORDS,
    doc="1 to 4 YCB boxes stacked and settled, one more released just above the top (SPEC A3)",
    preflight=stacking_assets,
    files=shipped_assets,
    # The camera also sees the settled stack before the placement (the placed box not yet there).
    scene_before_release=functools.partial(rows_before_release, prefix="initial", released_role="placed"),
    release_point=release_point,
    final_spec=final_spec, rest_rows=rest_rows, release_again=release_again,
    drawn_placements=stack_scene.drawn_placements,
))

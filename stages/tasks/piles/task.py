"""Task ``piles`` (SPEC B; thesis ch. 5): heavy objects dropped into a loose pile and settled.

Sampling, in this order, from the episode's generator (ranges under ``tasks.piles``):

- ``n ~ U{n_objects}``, the ground friction ``mu_g ~ U(ground_mu)`` and the pile radius
  ``R ~ U(pile_radius_m)``;
- per object: its shape ``~ U(shapes)``, its dimensions (:func:`sample_object`), a mass
  ``log m ~ U(log mass_kg)`` clipped so the density stays within ``density_kg_m3``, its
  friction ``mu ~ U(mu)``, a drop position uniform in the disc of radius R and a
  uniformly random orientation (a normalised 4-D Gaussian quaternion).

Objects are dropped one by one, in index order, each released at rest with its bounding
box ``release_clearance_m`` above the top of the pile so far (so it never starts inside
another and falls only a short way); the pile settles for at most ``drop_settle_s``
before the next drop, and after the last one until it rests
(:func:`stages.tasks.physics.settle`, whose ``time_limit_s`` decides ``timeout``). The
contacts at rest are then tabulated (:mod:`stages.tasks.piles.contacts`). Objects waiting
for their turn float high above, gravity compensated.

Physics choices (why): elliptic friction cones with ``impratio`` 10, because MuJoCo's
default pyramidal cones creep under a steady tangential load well below ``mu N`` (a
pull test would then measure the solver, not Coulomb friction); cylinders and pipes get
rolling friction (``rolling_friction_m``), without which one rolling on the ground never
comes to rest. MuJoCo mixes the friction of two touching geoms by taking the larger, so a
contact's coefficient is ``max(mu_a, mu_b)``; the stiction stage reads it per contact.
Shapes and geoms: :mod:`stages.tasks.piles.shapes`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from pydantic import Field, field_validator

from pipeline.errors import ConfigError
from pipeline.params import FloatRange, IntRange
from schemas.piles import PILE_EPISODES_V1, PILE_OBJECTS_V1, PILE_TRAJECTORY_V1, SHAPES
from stages.tasks.base import GROUND_RGBA, TASKS, EpisodeResult, SceneBox, Task, TaskParams
from stages.tasks.physics import FINAL_POSE_COLUMNS, PhysicsParams, pose_at_rest, settle
from stages.tasks.piles.contacts import object_contact_summary
from stages.tasks.piles.shapes import PileObject, ShapeParams, object_from_row, sample_object

OBJECT_RGBA = (0.62, 0.62, 0.62, 1.0)
IMPRATIO = 10.0


class PilesParams(ShapeParams, TaskParams):
    """``tasks.piles`` in ``params.yaml`` (metres, kilograms)."""

    episodes: int = Field(200, ge=1, le=10_000_000, description="piles to simulate")
    n_objects: IntRange(1, 16) = (3, 8)
    shapes: tuple[str, ...] = SHAPES
    mass_kg: FloatRange(1e-3, 1e4) = (1.0, 30.0)
    density_kg_m3: FloatRange(1.0, 1e5) = (150.0, 8000.0)
    mu: FloatRange(0.0, 5.0) = (0.3, 0.9)
    ground_mu: FloatRange(0.0, 5.0) = (0.4, 0.8)
    rolling_friction_m: float = Field(0.01, ge=0.0, le=0.1, description="rolling friction of cylinders and pipes (m)")
    pile_radius_m: FloatRange(0.0, 10.0) = (0.0, 0.15)
    release_clearance_m: float = Field(0.02, ge=0.0, le=5.0, description="gap above the pile's top at release (m)")
    drop_settle_s: float = Field(1.0, gt=0.0, le=60.0, description="longest settle between two drops (s)")

    @field_validator("shapes")
    @classmethod
    def _known_shapes(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = sorted(set(value) - set(SHAPES))
        if not value or unknown:
            raise ValueError(f"expected a non-empty list of {list(SHAPES)}, unknown {unknown}")
        return value


def _model_xml(objects: list[PileObject], ground_mu: float, physics: PhysicsParams, rolling_m: float,
               parked: bool) -> str:
    bodies = "".join(o.mjcf(f"o{i}", rolling_m, OBJECT_RGBA, gravcomp=1.0 if parked else 0.0)
                     for i, o in enumerate(objects))
    rgba = " ".join(map(str, GROUND_RGBA))
    return (
        f'<mujoco model="piles"><option timestep="{physics.timestep_s}" integrator="{physics.integrator}" '
        f'cone="elliptic" impratio="{IMPRATIO}"/>'
        '<visual><headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/></visual>'
        '<worldbody><light pos="0 0 4" dir="0 0 -1" directional="true"/>'
        f'<geom name="ground" type="plane" size="50 50 0.1" friction="{ground_mu} 0 0" rgba="{rgba}"/>'
        f"{bodies}</worldbody></mujoco>"
    )


def build_model(objects: list[PileObject], ground_mu: float, physics: PhysicsParams,
                rolling_m: float, parked: bool = False) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The pile's MuJoCo model (bodies ``o<i>``, ground geom ``ground``) and fresh data.

    ``parked``: compile every body gravity compensated (MuJoCo skips compensation unless
    some body has it at compile time); the drop loop then switches it off body by body.
    """
    model = mujoco.MjModel.from_xml_string(_model_xml(objects, ground_mu, physics, rolling_m, parked))
    return model, mujoco.MjData(model)


def _pile_top(model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int]) -> float:
    """Highest world z of the bounding boxes of ``geoms`` (m); 0 (the ground) if none."""
    top = 0.0
    for g in geoms:
        half = model.geom_aabb[g, 3:]
        top = max(top, float(data.geom_xpos[g][2] + np.abs(data.geom_xmat[g].reshape(3, 3)[2]) @ half))
    return top


def _random_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    return q / np.linalg.norm(q)


def _drop_one_by_one(model, data, objects, drops, body_ids, physics: PhysicsParams, p: PilesParams):
    """Release the objects in turn just above the pile so far; returns the release qpos and trajectory.

    Objects wait floating high above (gravity compensated) until their turn; each falls
    ``release_clearance_m`` plus what lies between it and the pile's top, then the pile
    settles for at most ``drop_settle_s`` before the next one.
    """
    n = len(objects)
    qpos_adr = np.array([model.jnt_qposadr[model.body_jntadr[b]] for b in body_ids])
    for i, b in enumerate(body_ids):  # parked: 10 m up, 1 m apart, never touching
        data.qpos[qpos_adr[i] : qpos_adr[i] + 7] = (0.0, 0.0, 10.0 + i, 1.0, 0.0, 0.0, 0.0)
        model.body_gravcomp[b] = 1.0
    release = np.zeros((n, 7))
    segment = physics.model_copy(update={"time_limit_s": p.drop_settle_s})
    times, poses, steps, placed = [], [], 0, []
    for i, (x, y, q) in enumerate(drops):
        mujoco.mj_forward(model, data)
        z = _pile_top(model, data, placed) + objects[i].half_height(q) + p.release_clearance_m
        release[i] = (x, y, z, *q)
        a = qpos_adr[i]
        data.qpos[a : a + 7] = release[i]
        data.qvel[model.jnt_dofadr[model.body_jntadr[body_ids[i]]] :][:6] = 0.0
        model.body_gravcomp[body_ids[i]] = 0.0
        placed += [g for g in range(model.ngeom) if model.geom_bodyid[g] == body_ids[i]]
        start = data.time
        last = i == n - 1
        fall_s = math.sqrt(2.0 * max(z - objects[i].half_height(q), 1e-3) / 9.81)
        out = settle(model, data, body_ids, physics if last else segment, min_time_s=start + fall_s)
        out.times_s[0] = start  # settle counts from 0; segments follow each other
        times.append(out.times_s if not times else out.times_s[1:])
        poses.append(out.poses if not poses else out.poses[1:])
        steps += out.steps
        if out.status in ("diverged", "left_world"):
            break
    status = out.status if (last or out.status in ("diverged", "left_world")) else "timeout"
    return release, status, steps, np.concatenate(times), np.concatenate(poses)


def simulate_pile_episode(p: PilesParams, physics: PhysicsParams, episode: int, rng: np.random.Generator) -> EpisodeResult:
    """Sample, build, drop and settle one pile; tabulate it (schemas.piles)."""
    n = int(rng.integers(p.n_objects[0], p.n_objects[1] + 1))
    ground_mu = float(rng.uniform(*p.ground_mu))
    radius = float(rng.uniform(*p.pile_radius_m))
    objects, drops = [], []
    for _ in range(n):
        objects.append(sample_object(p, rng))
        r, a = radius * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        drops.append((r * math.cos(a), r * math.sin(a), _random_quaternion(rng)))
    model, data = build_model(objects, ground_mu, physics, p.rolling_friction_m, parked=True)
    body_ids = [model.body(f"o{i}").id for i in range(n)]
    release, status, steps, times, poses = _drop_one_by_one(model, data, objects, drops, body_ids, physics, p)
    ok = status != "diverged"
    qvel = data.qvel.copy()
    if ok:
        data.qvel[:] = 0.0  # contacts at rest: the final pose, no motion
        mujoco.mj_forward(model, data)
    summary = object_contact_summary(model, data, n) if ok else [None] * n
    rows = []
    for i, o in enumerate(objects):
        b = body_ids[i]
        a, v = model.jnt_qposadr[model.body_jntadr[b]], model.jnt_dofadr[model.body_jntadr[b]]
        final = data.qpos[a : a + 7] if ok else np.full(7, math.nan)
        com = data.xipos[b] if ok else np.full(3, math.nan)
        rows.append({
            "episode": episode, "object": i, **o.row(), "mass_kg": float(model.body_mass[b]),
            "density_kg_m3": float(model.body_mass[b]) / o.volume,
            **dict(zip(("drop_x_m", "drop_y_m", "drop_z_m", "drop_qw", "drop_qx", "drop_qy", "drop_qz"), map(float, release[i]))),
            **dict(zip(FINAL_POSE_COLUMNS, map(float, final))),
            "com_x_m": float(com[0]), "com_y_m": float(com[1]), "com_z_m": float(com[2]),
            "final_speed_m_s": float(np.linalg.norm(qvel[v : v + 3])) if ok else math.nan,
            "final_angular_speed_rad_s": float(np.linalg.norm(qvel[v + 3 : v + 6])) if ok else math.nan,
            **(summary[i] or {"contact_points": 0, "ground_contact": False, "touching": [], "supports": []}),
        })
    episode_row = {
        "episode": episode, "status": status, "settle_time_s": float(data.time), "sim_steps": steps,
        "n_objects": n, "ground_mu": ground_mu, "rolling_friction_m": p.rolling_friction_m, "pile_radius_m": radius,
        "total_mass_kg": float(sum(r["mass_kg"] for r in rows)),
    }
    frame = f"e{episode}"
    scene = [SceneBox(f"{frame}/o{i}/{k}", f"{frame}/o{i}", pos, quat, size, OBJECT_RGBA)
             for i, o in enumerate(objects) for k, (pos, quat, size) in enumerate(o.scene_boxes())]
    return EpisodeResult(episode_row, rows, times, poses, scene)


def scene_xml(episode: dict, objects: list[dict], physics: PhysicsParams) -> str:
    """The MJCF that :func:`final_scene` compiles (for a model with instruments added)."""
    shapes = [object_from_row(row) for row in objects]
    return _model_xml(shapes, float(episode["ground_mu"]), physics, float(episode["rolling_friction_m"]), False)


def final_scene(episode: dict, objects: list[dict], physics: PhysicsParams) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The pile at rest, rebuilt from its table rows (``piles.episodes`` / ``piles.objects``)."""
    shapes = [object_from_row(row) for row in objects]
    model, data = build_model(shapes, float(episode["ground_mu"]), physics, float(episode["rolling_friction_m"]))
    pose_at_rest(model, data, objects)
    return model, data


def _no_features(*_args) -> None:
    raise ConfigError("task 'piles' has no placement features; its labels come from "
                      "'outcome run stiction --task piles'")


TASKS.add("piles", Task(
    name="piles", params_model=PilesParams, episode_schema=PILE_EPISODES_V1, object_schema=PILE_OBJECTS_V1,
    trajectory_profile=PILE_TRAJECTORY_V1, features_schema=PILE_OBJECTS_V1, simulate_episode=simulate_pile_episode,
    extract_features=_no_features, final_scene=final_scene,
    doc="3 to 8 heavy boxes, beams, cylinders, pipes and crates dropped into a loose pile (SPEC B)",
    kind="pile",
))

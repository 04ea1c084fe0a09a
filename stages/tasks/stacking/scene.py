"""The stacking task's scenes (SPEC A3): what is sampled per episode, and how a stack is
laid out before it settles (:mod:`stages.tasks.stacking.task` simulates it; the parameters:
:mod:`stages.tasks.stacking.params`).

The sampling order and ranges are described in :mod:`stages.tasks.stacking.task`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stages.tasks.stacking.geometry import FACES, box_rotation, face_half, rest_axis_of, rot_z
from stages.tasks.stacking.models import stacking_assets
from stages.tasks.stacking.params import StackingParams
from stages.tasks.ycb import YcbAsset


@dataclass(frozen=True)
class StackScene:
    """One episode's explicit values (metres, radians, world axes), sampled or written by hand.

    Attributes:
        assets: the stack members bottom-up, then the placed box.
        rest_axes: per box, the box axis pointing up in its nominal pose.
        base_xy, base_yaw_rad: the bottom member's centre and yaw.
        offsets_m: (n_stack, 2) each member's centre offset from its support's centre along the
            support's yaw direction and 90 degrees left of it (row 0, the base: zeros).
        yaw_steps_rad: (n_stack,) each member's yaw minus its support's (entry 0: 0).
        release_offset_m: the placed box's centre offset from the top member's settled centre,
            along the top member's yaw axes.
        release_yaw_rad: the placed box's yaw minus the top member's.
        release_roll_rad, release_pitch_rad: tilts about world x, then world y.
        release_clearance_m: gap between its lowest corner and the stack's highest point.
        release_velocity_m_s: its linear velocity at release (world frame).
    """

    assets: tuple[YcbAsset, ...]
    rest_axes: tuple[int, ...]
    base_xy: tuple[float, float]
    base_yaw_rad: float
    offsets_m: np.ndarray
    yaw_steps_rad: np.ndarray
    release_offset_m: tuple[float, float]
    release_yaw_rad: float
    release_roll_rad: float
    release_pitch_rad: float
    release_clearance_m: float
    release_velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def n_stack(self) -> int:
        return len(self.assets) - 1

    def yaws(self) -> np.ndarray:
        """Nominal world yaw of every stack member (rad)."""
        return self.base_yaw_rad + np.cumsum(self.yaw_steps_rad)


def sample_scene(p: StackingParams, rng: np.random.Generator) -> StackScene:
    """Draw one scene from ``rng`` in the fixed order of the module docstring."""
    assets = stacking_assets(p)
    n = int(rng.integers(p.n_stack[0], p.n_stack[1] + 1))
    names = [p.stack_box_types[i] for i in rng.integers(0, len(p.stack_box_types), size=n)]
    names.append(p.placed_box_types[int(rng.integers(0, len(p.placed_box_types)))])
    weights = np.asarray(p.face_weights) / sum(p.face_weights)
    faces = [FACES[i] for i in rng.choice(3, size=n + 1, p=weights)]
    chosen = tuple(assets[name] for name in names)
    rest_axes = tuple(rest_axis_of(a, face, p.min_stance_ratio if k < n else 0.0)
                      for k, (a, face) in enumerate(zip(chosen, faces)))
    e = p.ground_half_extent_m
    base_xy = tuple(float(v) for v in rng.uniform(-e, e, size=2))
    base_yaw = float(rng.uniform(-math.pi, math.pi))
    fractions = rng.uniform(*p.member_offset_fraction, size=(n - 1, 2))
    steps = rng.uniform(*p.member_yaw_rad, size=n - 1)
    release_fraction, release_yaw, roll, pitch, clearance, velocity = draw_release(p, rng)
    # Offsets are fractions of the supporting face, so one range suits every box size.
    supports = np.array([face_half(a, r) for a, r in zip(chosen[:n], rest_axes[:n])])
    offsets = np.concatenate([np.zeros((1, 2)), fractions * supports[:-1]])
    release = release_fraction * supports[-1]
    return StackScene(chosen, rest_axes, base_xy, base_yaw, offsets, np.concatenate([[0.0], steps]),
                      (float(release[0]), float(release[1])), float(release_yaw), float(roll), float(pitch),
                      float(clearance), velocity)


def drawn_placements(p: StackingParams, rng: np.random.Generator) -> dict[int, dict[str, float]]:
    """The drawn values of the episode ``rng`` starts, for its judged placement, the placed box
    (object ``n_stack``; ``Task.drawn_placements``): stack height, the boxes' kinds, the top
    member's offset, and the release (offset in m along the top member's axes, angles in
    rad, clearance in m, velocity in m/s)."""
    scene = sample_scene(p, rng)
    n = scene.n_stack
    kinds = {f"placed_{name}": float(scene.assets[-1].name == name) for name in p.placed_box_types}
    return {n: {"n_stack": float(n), **kinds, "placed_rest_axis": float(scene.rest_axes[-1]),
                "top_offset_m": float(np.linalg.norm(scene.offsets_m[-1])),
                "release_offset_x_m": scene.release_offset_m[0], "release_offset_y_m": scene.release_offset_m[1],
                "release_yaw_rad": scene.release_yaw_rad, "release_roll_rad": scene.release_roll_rad,
                "release_pitch_rad": scene.release_pitch_rad, "release_clearance_m": scene.release_clearance_m,
                "release_vx_m_s": scene.release_velocity_m_s[0], "release_vy_m_s": scene.release_velocity_m_s[1],
                "release_vz_m_s": scene.release_velocity_m_s[2]}}


def draw_release(p: StackingParams, rng: np.random.Generator) -> tuple[np.ndarray, float, float, float, float,
                                                                        tuple[float, float, float]]:
    """The placed box's release perturbation, drawn in this order: the offset fractions (2),
    the yaw, roll and pitch, the clearance, the down and side speeds, the side heading.

    Returns ``(offset fractions of the top face's half extents (2,), yaw_rad, roll_rad,
    pitch_rad, clearance_m, velocity_m_s (world frame))``; :func:`sample_scene` draws it
    last, and a fresh attempt (the corrective actions) draws it alone.
    """
    release_fraction = rng.uniform(*p.release_offset_fraction, size=2)
    release_yaw, roll, pitch = rng.uniform(*p.release_yaw_rad), *rng.uniform(*p.release_tilt_rad, size=2)
    clearance = rng.uniform(*p.release_clearance_m)
    down, side = rng.uniform(*p.release_down_speed_m_s), rng.uniform(*p.release_side_speed_m_s)
    heading = rng.uniform(-math.pi, math.pi)
    return (release_fraction, float(release_yaw), float(roll), float(pitch), float(clearance),
            (side * math.cos(heading), side * math.sin(heading), -down))


def nominal_stack(scene: StackScene) -> tuple[np.ndarray, np.ndarray]:
    """Box centres (n_stack, 3) and box-to-world rotations (n_stack, 3, 3) of the stack as built.

    Each member's bottom face lies exactly on its support's top face.
    """
    n = scene.n_stack
    yaws = scene.yaws()
    centres, rotations = np.zeros((n, 3)), np.zeros((n, 3, 3))
    for k in range(n):
        rotations[k] = box_rotation(yaws[k], scene.rest_axes[k])
        up = scene.assets[k].box_half_extents_m[scene.rest_axes[k]]
        if k == 0:
            centres[k] = (*scene.base_xy, up)
            continue
        down = scene.assets[k - 1].box_half_extents_m[scene.rest_axes[k - 1]]
        shift = rot_z(yaws[k - 1])[:, :2] @ scene.offsets_m[k]
        centres[k] = centres[k - 1] + shift + (0.0, 0.0, down + up)
    return centres, rotations

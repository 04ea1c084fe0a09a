"""Shapes of the ``piles`` task: sampling, geoms (MJCF), volume, table rows (schemas.piles).

Every object is one free MuJoCo body ``o<i>`` whose frame sits at the centre of its
bounding box. It is made of *parts* in that frame: boxes, or one cylinder along body z.

- ``box``: one box, sides ``~ U(box_size_m)``; ``beam``: one box ``~ U(beam_length_m)``
  long along x with a section ``~ U(beam_section_m)^2``;
- ``cylinder``: radius ``~ U(cylinder_radius_m)``, length ``~ U(cylinder_length_m)``;
- ``pipe``: :data:`PIPE_STAVES` box staves around body z, outer radius
  ``~ U(pipe_radius_m)``, wall ``~ U(pipe_wall_m)``, length ``~ U(pipe_length_m)`` (MuJoCo
  has no hollow primitive, and a mesh would be collided as its convex hull);
- ``crate``: floor and four walls, footprint ``~ U(crate_size_m)^2``, height
  ``~ U(crate_height_m)``, wall ``~ U(crate_wall_m)``, open at the top.

The first geom of object i is named ``o<i>/box`` (the task contract of
:class:`stages.tasks.base.Task`), the others ``o<i>/part<k>``. All parts share one
density, so the COM is the centre of volume (SPEC B).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from pipeline.params import FloatRange, Section

#: Staves of a pipe; a constant (not a parameter) so a table row rebuilds its object.
PIPE_STAVES = 10


class ShapeParams(Section):
    """Dimension ranges of the shapes (metres), the shape half of ``tasks.piles``."""

    box_size_m: FloatRange(0.01, 5.0) = (0.12, 0.35)
    beam_length_m: FloatRange(0.01, 5.0) = (0.5, 0.9)
    beam_section_m: FloatRange(0.01, 5.0) = (0.06, 0.12)
    cylinder_radius_m: FloatRange(0.01, 5.0) = (0.05, 0.14)
    cylinder_length_m: FloatRange(0.01, 5.0) = (0.12, 0.5)
    pipe_radius_m: FloatRange(0.01, 5.0) = (0.07, 0.15)
    pipe_length_m: FloatRange(0.01, 5.0) = (0.3, 0.8)
    pipe_wall_m: FloatRange(0.005, 1.0) = (0.02, 0.035)
    crate_size_m: FloatRange(0.01, 5.0) = (0.25, 0.45)
    crate_height_m: FloatRange(0.01, 5.0) = (0.15, 0.3)
    crate_wall_m: FloatRange(0.005, 1.0) = (0.02, 0.03)
    max_wall_share: float = Field(0.3, gt=0.0, le=0.5, description="a wall is at most this share of the outer size")


@dataclass(frozen=True)
class Part:
    """A geom in the body frame: ``kind`` box (``half`` = half sides) or cylinder (``half`` = r, r, half length)."""

    kind: str
    pos: tuple[float, float, float]
    yaw: float  # rotation about body z (rad)
    half: tuple[float, float, float]

    @property
    def volume(self) -> float:
        hx, hy, hz = self.half
        return 8.0 * hx * hy * hz if self.kind == "box" else math.pi * hx * hx * 2.0 * hz

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        return (math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2))


@dataclass(frozen=True)
class PileObject:
    """One object: ``shape``, outer ``size`` (m, body axes), ``wall`` (m), ``mu``, ``mass`` (kg), parts."""

    shape: str
    size: tuple[float, float, float]
    wall: float
    mu: float
    mass: float
    parts: tuple[Part, ...]

    @property
    def volume(self) -> float:
        """Material volume (m^3)."""
        return float(sum(p.volume for p in self.parts))

    def half_height(self, quat_wxyz: np.ndarray) -> float:
        """Half the world-z extent of the bounding box in orientation ``quat_wxyz`` (m)."""
        w, x, y, z = quat_wxyz
        row_z = np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
        return float(np.abs(row_z) @ np.asarray(self.size)) / 2.0

    def mjcf(self, name: str, rolling_m: float, rgba: tuple[float, ...], gravcomp: float = 0.0) -> str:
        """A free body ``name`` with the parts as geoms of one density (kg/m^3).

        Cylinders and pipes get rolling friction ``rolling_m`` (m, condim 6): without it
        one rolling on the ground never comes to rest.
        """
        rolls = self.shape in ("cylinder", "pipe")
        density = self.mass / self.volume
        colour = " ".join(map(str, rgba))
        geoms = []
        for k, p in enumerate(self.parts):
            geom = f"{name}/box" if k == 0 else f"{name}/part{k}"
            q = " ".join(f"{v:.17g}" for v in p.quaternion)
            pos = " ".join(f"{v:.17g}" for v in p.pos)
            size = " ".join(f"{v:.17g}" for v in p.half) if p.kind == "box" else f"{p.half[0]:.17g} {p.half[2]:.17g}"
            contact = f'condim="6" friction="{self.mu} 0 {rolling_m}"' if rolls else f'friction="{self.mu} 0 0"'
            geoms.append(f'<geom name="{geom}" type="{p.kind}" pos="{pos}" quat="{q}" size="{size}" '
                         f'density="{density:.17g}" {contact} rgba="{colour}"/>')
        return f'<body name="{name}" gravcomp="{gravcomp}"><freejoint/>{"".join(geoms)}</body>'

    def row(self) -> dict:
        """The shape columns of ``piles.objects``."""
        return {"shape": self.shape, "size_x_m": self.size[0], "size_y_m": self.size[1], "size_z_m": self.size[2],
                "wall_m": self.wall, "volume_m3": self.volume, "mu": self.mu}

    def scene_boxes(self) -> list[tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]]:
        """(position, quaternion wxyz, full size) of a box per part, body frame (a cylinder: its bounding box)."""
        return [(p.pos, p.quaternion, tuple(2.0 * h for h in p.half)) for p in self.parts]


def _parts(shape: str, size: tuple[float, float, float], wall: float) -> tuple[Part, ...]:
    sx, sy, sz = size
    if shape in ("box", "beam"):
        return (Part("box", (0.0, 0.0, 0.0), 0.0, (sx / 2, sy / 2, sz / 2)),)
    if shape == "cylinder":
        return (Part("cylinder", (0.0, 0.0, 0.0), 0.0, (sx / 2, sx / 2, sz / 2)),)
    if shape == "pipe":
        mid = sx / 2 - wall / 2
        half_t = mid * math.tan(math.pi / PIPE_STAVES)  # adjacent staves meet at the mid-wall circle
        return tuple(
            Part("box", (mid * math.cos(a), mid * math.sin(a), 0.0), a, (wall / 2, half_t, sz / 2))
            for a in (2 * math.pi * k / PIPE_STAVES for k in range(PIPE_STAVES))
        )
    if shape == "crate":
        hx, hy, hz, w = sx / 2, sy / 2, sz / 2, wall
        wall_z, wall_h = w / 2, (sz - w) / 2
        return (
            Part("box", (0.0, 0.0, -hz + w / 2), 0.0, (hx, hy, w / 2)),
            Part("box", (hx - w / 2, 0.0, wall_z), 0.0, (w / 2, hy, wall_h)),
            Part("box", (-hx + w / 2, 0.0, wall_z), 0.0, (w / 2, hy, wall_h)),
            Part("box", (0.0, hy - w / 2, wall_z), 0.0, (hx - w, w / 2, wall_h)),
            Part("box", (0.0, -hy + w / 2, wall_z), 0.0, (hx - w, w / 2, wall_h)),
        )
    raise ValueError(f"unknown shape {shape!r}")


def _dimensions(p, shape: str, rng: np.random.Generator) -> tuple[tuple[float, float, float], float]:
    u = rng.uniform
    if shape == "box":
        return tuple(float(v) for v in u(*p.box_size_m, size=3)), 0.0
    if shape == "beam":
        return (float(u(*p.beam_length_m)), float(u(*p.beam_section_m)), float(u(*p.beam_section_m))), 0.0
    if shape == "cylinder":
        d = 2.0 * float(u(*p.cylinder_radius_m))
        return (d, d, float(u(*p.cylinder_length_m))), 0.0
    if shape == "pipe":
        d, length = 2.0 * float(u(*p.pipe_radius_m)), float(u(*p.pipe_length_m))
        return (d, d, length), min(float(u(*p.pipe_wall_m)), p.max_wall_share * d / 2)
    side = u(*p.crate_size_m, size=2)
    size = (float(side[0]), float(side[1]), float(u(*p.crate_height_m)))
    return size, min(float(u(*p.crate_wall_m)), p.max_wall_share * min(size))


def sample_object(p, rng: np.random.Generator) -> PileObject:
    """Draw one object from ``rng`` (module docstring; ``p`` is the ``tasks.piles`` block).

    The mass is log-uniform in ``p.mass_kg`` and then clipped so that the density stays
    within ``p.density_kg_m3`` (a 30 kg object the size of a brick would be denser than
    lead), and finally into ``p.mass_kg`` again.
    """
    shape = str(p.shapes[int(rng.integers(len(p.shapes)))])
    size, wall = _dimensions(p, shape, rng)
    parts = _parts(shape, size, wall)
    volume = float(sum(part.volume for part in parts))
    lo, hi = p.mass_kg
    mass = math.exp(rng.uniform(math.log(lo), math.log(hi)))
    mass = min(max(mass, p.density_kg_m3[0] * volume), p.density_kg_m3[1] * volume)
    mu = float(rng.uniform(*p.mu))
    return PileObject(shape, size, wall, mu, float(min(max(mass, lo), hi)), parts)


def object_from_row(row: dict) -> PileObject:
    """Rebuild an object from its ``piles.objects`` row (shape, sizes, wall, mu, mass)."""
    size = (float(row["size_x_m"]), float(row["size_y_m"]), float(row["size_z_m"]))
    parts = _parts(str(row["shape"]), size, float(row["wall_m"]))
    return PileObject(str(row["shape"]), size, float(row["wall_m"]), float(row["mu"]), float(row["mass_kg"]), parts)

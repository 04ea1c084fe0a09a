"""The open rectangular container of the placement tasks: geometry, MJCF and drawing.

Container frame: origin at the centre of the inner floor surface, x along the inner
length, y along the inner width, z up. In the world the container stands on the ground
(z = 0) at (x, y) with yaw about z; its floor is ``wall_m`` thick, so the inner floor
surface is at world z = ``wall_m`` and the rim at ``wall_m + height_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field

from pipeline.params import Section
from stages.tasks.base import SceneBox

CONTAINER_RGBA = (0.16, 0.35, 0.8, 1.0)  # blue, as the thesis's figure 4.4
CONTAINER_PARTS = ("floor", "wall_px", "wall_nx", "wall_py", "wall_ny")


class NominalContainer(Section):
    """The nominal (unscaled) container; ``inner_x_m`` is the thesis's nominal width W."""

    inner_x_m: float = Field(0.5, gt=0.0, le=10.0, description="inner length along x (W)")
    inner_y_m: float = Field(0.5, gt=0.0, le=10.0, description="inner width along y")
    height_m: float = Field(0.25, gt=0.0, le=10.0, description="inner height, floor surface to rim")
    wall_m: float = Field(0.02, gt=0.0, le=1.0, description="wall and floor thickness")


@dataclass(frozen=True)
class Container:
    """A placed, scaled container (metres, radians, world frame)."""

    x_m: float
    y_m: float
    yaw_rad: float
    inner_x_m: float
    inner_y_m: float
    height_m: float
    wall_m: float

    @property
    def floor_z_m(self) -> float:
        return self.wall_m

    @property
    def rim_z_m(self) -> float:
        return self.wall_m + self.height_m

    def parts(self) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]:
        """(name, centre in the container body frame, half sizes) of the floor and four walls.

        The container body frame sits on the ground under the container centre; the
        container frame of the module docstring is this frame raised by ``wall_m``.
        """
        hx, hy, h, w = self.inner_x_m / 2, self.inner_y_m / 2, self.height_m, self.wall_m
        wall_z = w + h / 2
        return [
            ("floor", (0.0, 0.0, w / 2), (hx + w, hy + w, w / 2)),
            ("wall_px", (hx + w / 2, 0.0, wall_z), (w / 2, hy + w, h / 2)),
            ("wall_nx", (-hx - w / 2, 0.0, wall_z), (w / 2, hy + w, h / 2)),
            ("wall_py", (0.0, hy + w / 2, wall_z), (hx, w / 2, h / 2)),
            ("wall_ny", (0.0, -hy - w / 2, wall_z), (hx, w / 2, h / 2)),
        ]

    def quaternion_wxyz(self) -> tuple[float, float, float, float]:
        return (math.cos(self.yaw_rad / 2), 0.0, 0.0, math.sin(self.yaw_rad / 2))

    def mjcf(self, friction: float) -> str:
        """The container as a static MJCF body named ``container`` (geoms ``container/<part>``)."""
        q = self.quaternion_wxyz()
        geoms = "".join(
            f'<geom name="container/{name}" type="box" pos="{p[0]} {p[1]} {p[2]}" '
            f'size="{s[0]} {s[1]} {s[2]}" friction="{friction} 0.005 0.0001" rgba="{" ".join(map(str, CONTAINER_RGBA))}"/>'
            for name, p, s in self.parts()
        )
        return f'<body name="container" pos="{self.x_m} {self.y_m} 0" quat="{q[0]} {q[1]} {q[2]} {q[3]}">{geoms}</body>'

    def scene_boxes(self, frame: str) -> list[SceneBox]:
        """The floor and walls as boxes in ``frame`` (the container body frame)."""
        return [
            SceneBox(f"{frame}/{name}", frame, p, (1.0, 0.0, 0.0, 0.0), tuple(2 * v for v in s), CONTAINER_RGBA)
            for name, p, s in self.parts()
        ]


def sample_container(p: Any, rng: np.random.Generator) -> tuple[Container, np.ndarray]:
    """The container of SPEC A1: per-axis scale of ``p.nominal_container``, pose uniform in SE(2).

    Draws, in this order: the scale (3,), x and y (m), yaw (rad). Any params with the
    fields ``container_scale``, ``ground_half_extent_m`` and ``nominal_container`` do.
    """
    scale = rng.uniform(*p.container_scale, size=3)
    e = p.ground_half_extent_m
    x, y = rng.uniform(-e, e, size=2)
    yaw = rng.uniform(-math.pi, math.pi)
    nominal = p.nominal_container
    container = Container(
        float(x), float(y), float(yaw),
        nominal.inner_x_m * scale[0], nominal.inner_y_m * scale[1], nominal.height_m * scale[2], nominal.wall_m,
    )
    return container, scale


def drawn_container(scale: np.ndarray) -> dict[str, float]:
    """The drawn container values that shape a placement's outcome (``Task.drawn_placements``)."""
    return {"container_scale_x": float(scale[0]), "container_scale_y": float(scale[1]),
            "container_scale_z": float(scale[2])}


def drawn_offset(container: Container, offset_xy: np.ndarray) -> dict[str, float]:
    """A drop offset from the container centre (world axes, m) in the container's own axes,
    as a share of its inner half width along each axis (1: above the inner wall), and
    the same in metres (``Task.drawn_placements``)."""
    c, s = math.cos(container.yaw_rad), math.sin(container.yaw_rad)
    along = c * float(offset_xy[0]) + s * float(offset_xy[1])
    across = -s * float(offset_xy[0]) + c * float(offset_xy[1])
    return {"offset_along_m": along, "offset_across_m": across,
            "offset_along_share": float(along / (container.inner_x_m / 2)),
            "offset_across_share": float(across / (container.inner_y_m / 2))}

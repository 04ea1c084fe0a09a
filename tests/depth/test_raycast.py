"""Ray casting of MuJoCo scenes: depth and instance mask of known boxes, coarse vs exact casting."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pipeline.errors import InputError
from schemas.depth import MASK_CONTAINER, MASK_FIRST_OBJECT, MASK_GROUND, MASK_NOTHING
from stages.depth.camera import Intrinsics
from stages.depth.raycast import geom_labels, raycast
from stages.depth.viewpoint import CameraPose, look_from

INTR = Intrinsics(width=160, height=120, fx=145.0, fy=145.0)
DOWN = CameraPose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 2.0]))  # x right, y down, looking -z


# Four more boxes, tilted, one of them a 2 cm thin rod, and an oblique view of them all.
OBLIQUE_BOXES = "".join(
    f'<body name="o{i}" pos="{x} {y} {z}" euler="{a} {b} {c}"><freejoint/>'
    f'<geom name="o{i}/box" type="box" size="{sx} {sy} {sz}"/></body>'
    for i, (x, y, z, a, b, c, sx, sy, sz) in enumerate([
        (0.5, 0.3, 0.1, 10, 20, 30, 0.05, 0.1, 0.1), (-0.3, -0.2, 0.15, 0, 45, 10, 0.15, 0.05, 0.15),
        (0.2, -0.5, 0.05, 30, 0, 60, 0.12, 0.12, 0.05), (0.0, 0.4, 0.3, 5, 5, 5, 0.01, 0.3, 0.02),
    ], start=1)
)
OBLIQUE_POSE = look_from(np.array([0.1, 0.0, 0.15]), 1.3, 55.0, 30.0)


def scene(extra: str = "") -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Ground, a container floor slab and one box ``o0`` (0.4 m cube centred at z = 0.2)."""
    xml = (
        '<mujoco><worldbody><geom name="ground" type="plane" size="50 50 0.1"/>'
        '<body name="container" pos="0.8 0 0"><geom name="container/floor" type="box" size="0.2 0.2 0.01" pos="0 0 0.01"/></body>'
        f'<body name="o0" pos="0 0 0.2"><freejoint/><geom name="o0/box" type="box" size="0.2 0.2 0.2"/></body>{extra}'
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("step", [1, 2, 3])
def test_box_below_a_downward_camera_has_the_right_depth_and_mask(step):
    model, data = scene()
    cast = raycast(model, data, DOWN, INTR, step_px=step)
    v, u = int(INTR.cy), int(INTR.cx)
    # The box top (z = 0.4) is 1.6 m below the camera at 2 m; the ground 2 m.
    assert cast.depth_m[v, u] == pytest.approx(1.6, abs=1e-6)
    assert cast.mask[v, u] == MASK_FIRST_OBJECT
    assert cast.depth_m[2, 2] == pytest.approx(2.0, abs=1e-6) and cast.mask[2, 2] == MASK_GROUND
    # The box's top face spans |x| <= 0.2 m at 1.6 m: 0.2 / 1.6 * fx = 18.1 px either side.
    row = cast.mask[v]
    cols = np.flatnonzero(row == MASK_FIRST_OBJECT)
    assert cols.min() == pytest.approx(INTR.cx - 18.1, abs=1.0) and cols.max() == pytest.approx(INTR.cx + 18.1, abs=1.0)
    # The container slab at x = 0.6 .. 1.0 m, top 2 cm up, to the right of the image
    # centre: its top at 1.98 m, its inner side face (seen obliquely) up to 2 m.
    slab = cast.mask == MASK_CONTAINER
    depths = cast.depth_m[slab]
    assert np.mean(np.isclose(depths, 1.98, atol=1e-5)) > 0.9 and np.all((depths > 1.98 - 1e-5) & (depths <= 2.0))
    assert np.all(np.flatnonzero(slab.any(axis=0)) > INTR.cx)
    assert np.isfinite(cast.depth_m).all()


def test_depth_is_z_along_the_optical_axis_not_the_ray_length():
    model, data = scene()
    cast = raycast(model, data, DOWN, INTR, step_px=1)
    ground = cast.mask == MASK_GROUND
    assert np.allclose(cast.depth_m[ground], 2.0, atol=1e-5)  # a plane facing the camera: constant z


def test_a_camera_looking_at_the_sky_sees_nothing():
    model, data = scene()
    up = look_from(np.array([0.0, 0.0, 5.0]), 1.0, -89.0, 0.0)  # 1 m below a point at 5 m, looking up
    cast = raycast(model, data, up, INTR)
    assert np.isnan(cast.depth_m).all() and (cast.mask == MASK_NOTHING).all()


def test_max_depth_cuts_far_surfaces():
    model, data = scene()
    cast = raycast(model, data, DOWN, INTR, max_depth_m=1.9)
    assert np.isnan(cast.depth_m[2, 2]) and cast.mask[2, 2] == MASK_NOTHING
    assert cast.depth_m[int(INTR.cy), int(INTR.cx)] == pytest.approx(1.6, abs=1e-6)


def test_coarse_casting_matches_every_ray_on_a_cluttered_oblique_view():
    model, data = scene(OBLIQUE_BOXES)
    pose = OBLIQUE_POSE
    intr = Intrinsics()
    exact = raycast(model, data, pose, intr, step_px=1)
    for step in (2, 3):
        coarse = raycast(model, data, pose, intr, step_px=step)
        assert coarse.rays_cast < 0.5 * exact.rays_cast
        same = (coarse.mask == exact.mask) & np.isclose(coarse.depth_m, exact.depth_m, rtol=1e-5, atol=0, equal_nan=True)
        # Only slivers under `step` px may differ (the 2 cm thin rod included).
        assert same.mean() > 0.9999, (step, int((~same).sum()))


def test_unlabelled_geoms_are_an_input_error():
    model, _ = scene('<geom name="lamp" type="sphere" size="0.1" pos="0 0 3"/>')
    with pytest.raises(InputError, match="lamp"):
        geom_labels(model)

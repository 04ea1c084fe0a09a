"""Intrinsics validation, pixel rays, back-projection and projection."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError, InputError
from stages.depth.camera import Intrinsics, backproject, pixel_rays, project


def test_defaults_are_kinect_v1_depth_camera():
    intr = Intrinsics()
    assert (intr.width, intr.height, intr.fx, intr.fy) == (640, 480, 580.0, 580.0)
    assert (intr.cx, intr.cy) == (319.5, 239.5)
    assert intr.shape == (480, 640)
    np.testing.assert_allclose(intr.matrix(), [[580, 0, 319.5], [0, 580, 239.5], [0, 0, 1]])


def test_principal_point_defaults_to_centre_of_given_size():
    intr = Intrinsics(width=320, height=240, fx=290.0, fy=290.0)
    assert (intr.cx, intr.cy) == (159.5, 119.5)


@pytest.mark.parametrize("field, value", [("fx", 0.0), ("fy", -5.0), ("width", 0), ("fx", float("nan"))])
def test_bad_focal_or_size_is_config_error_naming_field(field, value):
    with pytest.raises(ConfigError, match=rf"Intrinsics\.{field}:"):
        Intrinsics(**{field: value})


@pytest.mark.parametrize("field, value", [("cx", 640.0), ("cx", -1.0), ("cy", 480.0)])
def test_principal_point_outside_image_is_config_error(field, value):
    with pytest.raises(ConfigError, match=rf"{field}: expected a principal point inside the image"):
        Intrinsics(**{field: value})


def test_unknown_key_and_model_validate_are_config_errors():
    with pytest.raises(ConfigError, match="focal"):
        Intrinsics(focal=500.0)
    with pytest.raises(ConfigError, match=r"Intrinsics\.fx"):
        Intrinsics.model_validate({"fx": -1.0})
    assert Intrinsics.model_validate({"fx": 500.0}).fx == 500.0


def test_intrinsics_are_frozen_and_hashable():
    intr = Intrinsics()
    with pytest.raises(Exception):
        intr.fx = 1.0  # type: ignore[misc]
    assert hash(intr) == hash(Intrinsics())


def test_pixel_rays_follow_opencv_convention():
    intr = Intrinsics(width=5, height=3, fx=2.0, fy=4.0, cx=2.0, cy=1.0)
    rays = pixel_rays(intr)
    assert rays.shape == (3, 5, 3) and rays.dtype == np.float32
    np.testing.assert_allclose(rays[1, 2], [0.0, 0.0, 1.0])  # principal point looks along +z
    np.testing.assert_allclose(rays[1, 4], [1.0, 0.0, 1.0])  # right of centre: +x
    np.testing.assert_allclose(rays[2, 2], [0.0, 0.25, 1.0])  # below centre: +y (down)
    assert not rays.flags.writeable


def test_backproject_then_project_round_trips():
    intr = Intrinsics(width=64, height=48, fx=58.0, fy=60.0, cx=30.2, cy=25.7)
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 4.0, intr.shape).astype(np.float32)
    depth[5, 7] = np.nan
    points = backproject(depth, intr)
    assert points.shape == (48, 64, 3)
    assert np.isnan(points[5, 7]).all()
    np.testing.assert_allclose(points[..., 2], depth, equal_nan=True)
    uv, z = project(points, intr)
    v, u = np.mgrid[0:48, 0:64]
    ok = np.isfinite(depth)
    np.testing.assert_allclose(uv[ok, 0], u[ok], atol=1e-3)
    np.testing.assert_allclose(uv[ok, 1], v[ok], atol=1e-3)
    np.testing.assert_allclose(z[ok], depth[ok], rtol=1e-6)


def test_project_points_behind_camera_are_nan():
    uv, _ = project(np.array([[0.1, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2.0]]), Intrinsics())
    assert np.isnan(uv[:2]).all()
    np.testing.assert_allclose(uv[2], [319.5, 239.5])
    with pytest.raises(InputError, match=r"\(\.\.\., 3\)"):
        project(np.zeros((4, 2)), Intrinsics())


def test_depth_image_checks():
    intr = Intrinsics(width=8, height=6, fx=8.0, fy=8.0)
    with pytest.raises(InputError, match=r"shape .*\(6, 8\)"):
        backproject(np.ones((8, 6), np.float32), intr)
    with pytest.raises(InputError, match="pixels <= 0"):
        backproject(np.zeros((6, 8), np.float32), intr)
    with pytest.raises(InputError, match="dtype uint16"):
        backproject(np.ones((6, 8), np.uint16), intr)
    inf = np.full((6, 8), np.inf, np.float32)
    assert np.isnan(backproject(inf, intr)).all()  # +inf = ray hit nothing

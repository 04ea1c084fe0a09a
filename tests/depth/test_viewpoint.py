"""Per-episode viewpoints: they look at the container, follow their ranges, and detect a camera inside a geom."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.params import validate
from stages.depth.camera import Intrinsics, project
from stages.depth.viewpoint import ViewpointParams, geom_containing, look_from, sample_viewpoint

CENTRE = np.array([0.7, -0.4, 0.17])


@pytest.mark.parametrize("elevation", [0.0, 45.0, 75.0, 90.0])
def test_look_from_puts_the_target_on_the_optical_axis(elevation):
    pose = look_from(CENTRE, 1.3, elevation, 40.0)
    rot = pose.rotation
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-12) and np.linalg.det(rot) == pytest.approx(1.0)
    in_camera = pose.world_to_camera() @ np.append(CENTRE, 1.0)
    assert np.allclose(in_camera[:3], [0.0, 0.0, 1.3], atol=1e-12)  # straight ahead, 1.3 m away
    assert abs(rot[2, 0]) < 1e-12  # image x stays horizontal: no roll
    assert pose.position[2] - CENTRE[2] == pytest.approx(1.3 * math.sin(math.radians(elevation)))
    if elevation < 90.0:
        assert rot[2, 1] < 0  # image "down" points downwards in the world


def test_sampled_viewpoints_follow_their_ranges_and_look_at_the_container():
    params = ViewpointParams()
    intr = Intrinsics()
    yaw = 0.6
    for episode in range(50):
        view = sample_viewpoint(params, CENTRE, yaw, np.random.default_rng(episode))
        assert params.distance_m[0] <= view.distance_m <= params.distance_m[1]
        assert params.elevation_deg[0] <= view.elevation_deg <= params.elevation_deg[1]
        assert np.all(np.abs(view.target - CENTRE) <= params.target_jitter_m)
        offset = view.pose.position - view.target
        assert np.linalg.norm(offset) == pytest.approx(view.distance_m)
        azimuth = math.degrees(math.atan2(offset[1], offset[0])) - math.degrees(yaw)
        assert (azimuth - view.azimuth_deg + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-9)
        uv, z = project((CENTRE - view.pose.position) @ view.pose.rotation, intr)
        # The container centre is within the jitter's reach of the principal point.
        assert z > 0 and np.hypot(uv[0] - intr.cx, uv[1] - intr.cy) < intr.fx * 0.09 / view.distance_m


def test_viewpoints_depend_only_on_their_generator():
    a = sample_viewpoint(ViewpointParams(), CENTRE, 0.0, np.random.default_rng(7))
    b = sample_viewpoint(ViewpointParams(), CENTRE, 0.0, np.random.default_rng(7))
    assert np.array_equal(a.pose.world_to_camera(), b.pose.world_to_camera())


def test_a_camera_inside_a_box_or_below_the_ground_is_detected():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom name="ground" type="plane" size="5 5 0.1"/>'
        '<body name="o0" pos="1 0 0.2" euler="0 0 30"><geom name="o0/box" type="box" size="0.3 0.1 0.2"/></body>'
        "</worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert geom_containing(model, data, np.array([1.2, 0.1, 0.3])) == "o0/box"  # inside the rotated box
    assert geom_containing(model, data, np.array([1.0, 0.25, 0.3])) is None  # beside it (0.1 m half-width)
    assert geom_containing(model, data, np.array([-2.0, 0.0, -0.01])) == "ground"
    assert geom_containing(model, data, np.array([0.0, 0.0, 1.0])) is None


def test_ranges_are_validated():
    with pytest.raises(ConfigError, match="elevation_deg"):
        validate(ViewpointParams, {"elevation_deg": [50.0, 40.0]})
    with pytest.raises(ConfigError, match="distance_m"):
        validate(ViewpointParams, {"distance_m": [-1.0, 1.0]})

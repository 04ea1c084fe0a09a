"""The container_distance channel against points transformed one by one."""

import numpy as np
import pytest

from stages.depth.container_frame import ContainerBox, container_distance

FX = FY = 200.0
CX, CY = 32.0, 24.0


def looking_down(height_m: float) -> np.ndarray:
    """Camera ``height_m`` above the world origin, OpenCV axes: x = world x, y = world -y, z = world -z."""
    pose = np.eye(4)
    pose[:3, :3] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]
    pose[2, 3] = height_m
    return pose


def test_values_at_known_points():
    box = ContainerBox(0.0, 0.0, 0.02, 0.0, 0.4, 0.2, 0.1)  # rim at world z = 0.12
    depth = np.full((48, 64), 1850, dtype=np.uint16)  # the plane world z = 0.15: 3 cm above the rim
    depth[0, 0] = 0
    out = container_distance(depth, looking_down(2.0), FX, FY, CX, CY, (0, 0), box)
    assert out.shape == depth.shape and out.dtype == np.float32
    assert out[int(CY), int(CX)] == pytest.approx(0.3, abs=1e-4)  # 0.03 m / 0.1 m
    assert out[0, 0] == 1.0  # no depth: outside
    depth[:] = 1950  # world z = 0.05: 3 cm above the floor, 7 cm below the rim
    out = container_distance(depth, looking_down(2.0), FX, FY, CX, CY, (0, 0), box)
    assert out[int(CY), int(CX)] == pytest.approx(-0.7, abs=1e-4)  # the nearest wall is 10 cm away along y
    u = int(CX + 0.25 / 1.95 * FX)  # x = 0.25 m: 5 cm beyond the wall at x = 0.2
    x = (u - CX) / FX * 1.95
    assert x > 0.22 and out[int(CY), u] == pytest.approx((x - 0.2) / 0.1, abs=1e-4)


def test_matches_pointwise_transform_for_a_turned_box_and_a_window():
    rng = np.random.default_rng(3)
    box = ContainerBox(0.3, -0.2, 0.01, 0.7, 0.35, 0.25, 0.14)
    angle = 0.5  # camera tilted about its x axis, then moved
    tilt = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    pose = looking_down(1.4)
    pose[:3, :3] = pose[:3, :3] @ tilt
    pose[:3, 3] += [0.2, -0.5, 0.0]
    depth = rng.integers(900, 1600, size=(20, 30)).astype(np.uint16)
    origin = (10, 7)
    out = container_distance(depth, pose, FX, FY, CX, CY, origin, box, scale_m=1.0)
    v, u = np.mgrid[0:20, 0:30]
    z = depth * 1e-3
    camera = np.stack([(u + origin[0] - CX) / FX * z, (v + origin[1] - CY) / FY * z, z, np.ones_like(z)], axis=-1)
    world = camera @ pose.T
    local = world @ box.world_to_container().T
    expected = np.maximum.reduce([np.abs(local[..., 0]) - 0.175, np.abs(local[..., 1]) - 0.125, local[..., 2] - 0.14])
    np.testing.assert_allclose(out, np.clip(expected, -1, 1), atol=2e-5)
    # The container frame's origin maps to the box's floor centre in the world.
    np.testing.assert_allclose(np.linalg.inv(box.world_to_container())[:3, 3], [0.3, -0.2, 0.01])

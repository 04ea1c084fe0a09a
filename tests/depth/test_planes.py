"""Ground-plane removal on a synthetic tilted ground plane with an object in front."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError, InputError
from stages.depth.camera import Intrinsics, pixel_rays
from stages.depth.kinect import simulate_kinect
from stages.depth.kinect_params import KinectParams
from stages.depth.planes import PlaneRemovalParams, fit_plane, fit_plane_strided, plane_distance, remove_ground_plane

INTR = Intrinsics()
HEIGHT_M, PITCH = 1.0, np.radians(35.0)
# The ground in the camera frame of a camera 1 m up, pitched down 35 deg (y down, z
# forward): world "up" is (0, -cos p, -sin p), so n . p + h = 0 on the ground.
GROUND = (0.0, -np.cos(PITCH), -np.sin(PITCH), HEIGHT_M)


def scene() -> tuple[np.ndarray, np.ndarray]:
    """Ideal depth of the ground plus an upright board 1.2 m away; mask of the board."""
    n_dot_r = pixel_rays(INTR) @ np.array(GROUND[:3], dtype=np.float32)
    with np.errstate(divide="ignore"):
        depth = np.where(n_dot_r < 0, -HEIGHT_M / n_dot_r, np.nan).astype(np.float32)
    board = np.zeros(INTR.shape, dtype=bool)
    board[150:300, 250:400] = True
    depth[board] = np.fmin(depth[board], 1.2)
    return depth, board & (depth == np.float32(1.2))


def test_removes_ground_keeps_object_and_finds_the_plane():
    ideal, board = scene()
    noisy = simulate_kinect(ideal, INTR, KinectParams(), np.random.default_rng(0))
    result = remove_ground_plane(noisy, INTR, PlaneRemovalParams())
    a, b, c, d = result.plane
    assert np.degrees(np.arccos(np.clip(np.dot((a, b, c), GROUND[:3]), -1, 1))) < 1.0
    assert d == pytest.approx(HEIGHT_M, abs=0.01)
    ground = ~board & np.isfinite(noisy) & (ideal < 2.0)
    assert result.plane_mask[ground].mean() > 0.95
    kept = board & np.isfinite(noisy)
    assert np.isfinite(result.depth_m[kept]).mean() > 0.99
    assert np.isnan(result.depth_m[result.plane_mask]).all()
    assert result.depth_m.dtype == np.float32


def test_noise_free_distances_vanish_on_the_ground():
    ideal, board = scene()
    dist = plane_distance(ideal, INTR, GROUND)
    ground = ~board & np.isfinite(ideal)
    assert np.abs(dist[ground]).max() < 1e-4
    assert np.all(dist[board] > 0.05)  # the board stands above the ground, camera side


def test_fit_is_reproducible():
    ideal, _ = scene()
    noisy = simulate_kinect(ideal, INTR, KinectParams(), np.random.default_rng(1))
    params = PlaneRemovalParams(seed=3)
    first = remove_ground_plane(noisy, INTR, params)
    for _ in range(3):
        again = remove_ground_plane(noisy, INTR, params)
        assert again.plane == first.plane
        np.testing.assert_array_equal(again.depth_m, first.depth_m)


def test_disabled_returns_the_input():
    ideal, _ = scene()
    result = remove_ground_plane(ideal, INTR, PlaneRemovalParams(enabled=False))
    np.testing.assert_array_equal(result.depth_m, ideal)
    assert result.plane is None and not result.plane_mask.any()
    assert result.depth_m is not ideal


def test_frame_that_sees_nothing_is_an_input_error():
    empty = np.full(INTR.shape, np.nan, dtype=np.float32)
    with pytest.raises(InputError, match="sees nothing"):
        remove_ground_plane(empty, INTR, PlaneRemovalParams())
    empty[0, :2] = 1.0
    with pytest.raises(InputError, match="got 2"):
        fit_plane(empty, INTR, PlaneRemovalParams())


@pytest.mark.parametrize("kwargs, match", [
    ({"distance_threshold_m": 0.0}, r"PlaneRemovalParams\.distance_threshold_m"),
    ({"ransac_n": 2}, r"PlaneRemovalParams\.ransac_n"),
    ({"seed": -1}, r"PlaneRemovalParams\.seed"),
    ({"threshold": 0.1}, "extra inputs are not permitted"),
])
def test_params_errors_are_config_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        PlaneRemovalParams(**kwargs)


def test_fit_is_the_same_in_concurrent_threads():
    """Every hypothesis comes from the seeded generator: concurrent fits of a frame whose
    ground carries a low slab (RANSAC hypotheses on it or on the ground compete) all
    return the same plane, bit for bit."""
    from concurrent.futures import ThreadPoolExecutor

    ideal, _ = scene()
    rays = pixel_rays(INTR) @ np.array(GROUND[:3], dtype=np.float32)
    slab = np.zeros(INTR.shape, dtype=bool)
    slab[330:470, 60:580] = True  # a slab 15 mm high on the ground in front
    with np.errstate(divide="ignore"):
        raised = np.where(rays < 0, -(HEIGHT_M - 0.015) / rays, np.nan).astype(np.float32)
    ideal[slab] = np.fmin(ideal[slab], raised[slab])
    noisy = simulate_kinect(ideal, INTR, KinectParams(), np.random.default_rng(2))
    params = PlaneRemovalParams(distance_threshold_m=0.012, iterations=100, max_fit_points=3000)
    with ThreadPoolExecutor(max_workers=4) as pool:
        planes = list(pool.map(lambda _: fit_plane(noisy, INTR, params), range(24)))
    assert len(set(planes)) == 1


def test_hypotheses_scored_in_blocks_give_the_same_plane(monkeypatch):
    import stages.depth.planes as planes

    ideal, _ = scene()
    noisy = simulate_kinect(ideal, INTR, KinectParams(), np.random.default_rng(4))
    params = PlaneRemovalParams(iterations=300, max_fit_points=2000)
    whole = fit_plane(noisy, INTR, params)
    monkeypatch.setattr(planes, "_DISTANCE_BLOCK", 2000 * 7)  # 7 hypotheses per block, a ragged last one
    assert fit_plane(noisy, INTR, params) == whole


def test_a_fit_on_a_coarser_grid_finds_the_same_plane():
    depth, _ = scene()
    measured = simulate_kinect(depth, INTR, KinectParams(), np.random.default_rng(4))
    params = PlaneRemovalParams(iterations=50, max_fit_points=1000)
    full = np.array(fit_plane(measured, INTR, PlaneRemovalParams()))
    for stride in (1, 2, 4):
        coarse = np.array(fit_plane_strided(measured, INTR, params, stride))
        assert np.degrees(np.arccos(min(1.0, float(coarse[:3] @ full[:3])))) < 0.2
        assert abs(coarse[3] - full[3]) < 0.003 and abs(coarse[3] - HEIGHT_M) < 0.01

"""Kinect v1 sensor model on synthetic planes and steps (no renderer needed)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError, InputError
from stages.depth.camera import Intrinsics
from stages.depth.effects import jitter_nearest, smooth_field
from stages.depth.kinect import depth_step_m, from_millimetres_u16, nguyen_sigma_z, simulate_kinect, to_millimetres_u16
from stages.depth.kinect_params import KinectParams
from stages.depth.patch_stats import quantisation_step

INTR = Intrinsics()
SWITCHES = ("projector_shadow", "disparity_noise", "quantise_disparity", "regional_field", "lateral_jitter",
            "edge_dropout", "thin_dropout", "range_limits", "grazing_limit")
STEP_COEFF = 2.85e-3  # shared/real-depth: distinct depths spaced by about 2.85e-3 z^2 m


def only(*effects: str, **constants) -> KinectParams:
    """Params with just the named effects switched on."""
    return KinectParams(**{name: name in effects for name in SWITCHES}, **constants)


def plane(z: float, intr: Intrinsics = INTR) -> np.ndarray:
    return np.full(intr.shape, z, dtype=np.float32)


def step(z_left: float, z_right: float, split: int = 320) -> np.ndarray:
    depth = plane(z_left)
    depth[:, split:] = z_right
    return depth


@pytest.mark.parametrize("z", [1.0, 1.5, 2.0, 3.0])
def test_distinct_depths_spaced_by_disparity_step(z):
    out = simulate_kinect(plane(z), INTR, KinectParams(), np.random.default_rng(1))
    measured = quantisation_step(out)
    assert measured == pytest.approx(STEP_COEFF * z * z, rel=0.10)
    assert measured == pytest.approx(float(depth_step_m(z)), rel=0.02)


@pytest.mark.parametrize("z", [1.0, 1.5, 2.0, 2.5])
def test_per_pixel_std_matches_nguyen(z):
    rng = np.random.default_rng(2)
    frames = np.stack([simulate_kinect(plane(z), INTR, KinectParams(), rng) for _ in range(10)])
    per_pixel = np.sqrt(np.nanmean(np.nanvar(frames, axis=0, ddof=1)))
    assert per_pixel == pytest.approx(float(nguyen_sigma_z(z)), rel=0.25)


@pytest.mark.parametrize("z_front, z_back", [(1.0, 1.5), (0.8, 2.0), (1.2, 1.3), (0.6, 4.0)])
def test_shadow_width_left_of_foreground(z_front, z_back):
    out = simulate_kinect(step(z_back, z_front), INTR, only("projector_shadow"), np.random.default_rng(0))
    expected = INTR.fx * 0.075 * (1.0 / z_front - 1.0 / z_back)
    widths = np.isnan(out[:, :320]).sum(axis=1)
    assert np.abs(widths - expected).max() <= 1.0
    assert not np.isnan(out[:, :320 - int(np.ceil(expected)) - 1]).any()  # shadow hugs the edge
    assert not np.isnan(out[:, 320:]).any()


def test_no_shadow_when_foreground_is_on_the_projector_far_side():
    out = simulate_kinect(step(1.0, 1.5), INTR, only("projector_shadow"), np.random.default_rng(0))
    assert not np.isnan(out).any()


def test_shadow_scales_with_output_focal_length():
    intr = Intrinsics(fx=520.9, fy=521.0, cx=325.1, cy=249.7)
    out = simulate_kinect(step(2.0, 0.8), intr, only("projector_shadow"), np.random.default_rng(0))
    expected = 520.9 * 0.075 * (1 / 0.8 - 1 / 2.0)
    assert np.abs(np.isnan(out).sum(axis=1) - expected).max() <= 1.0


def test_jitter_reads_neighbours_without_blending():
    ramp = np.broadcast_to(np.arange(640, dtype=np.float32) + 1.0, INTR.shape).copy()
    shifted = jitter_nearest(ramp, 0.75, np.random.default_rng(4))
    displacement = (shifted - ramp)[8:-8, 8:-8]
    assert np.array_equal(shifted, np.round(shifted))  # whole-pixel reads only
    assert 0.6 < displacement.std() < 1.0  # about 0.75 px, plus rounding
    assert abs(displacement.mean()) < 0.05


def test_no_flying_pixels_at_steps_with_every_effect_on():
    z_back, z_front = 1.5, 1.0
    rng = np.random.default_rng(5)
    jitter_only = simulate_kinect(step(z_back, z_front), INTR, only("lateral_jitter"), rng)
    assert set(np.unique(jitter_only[np.isfinite(jitter_only)])) <= {np.float32(z_back), np.float32(z_front)}
    edge_cols = np.argmax(jitter_only[:, 300:340] == np.float32(z_front), axis=1)
    assert np.unique(edge_cols).size >= 3  # the edge really is ragged

    for _ in range(3):
        out = simulate_kinect(step(z_back, z_front), INTR, KinectParams(), rng)
        near = out[:, 290:350]
        vals = near[np.isfinite(near)]
        tol = {z: 5 * nguyen_sigma_z(z) + 2 * depth_step_m(z) for z in (z_back, z_front)}
        close = (np.abs(vals - z_front) < tol[z_front]) | (np.abs(vals - z_back) < tol[z_back])
        assert close.all(), np.sort(vals[~close])[:10]
        assert (np.abs(vals - z_front) < tol[z_front]).any() and (np.abs(vals - z_back) < tol[z_back]).any()


def test_edge_dropout_is_random_and_local_to_discontinuities():
    out = simulate_kinect(step(1.5, 1.0), INTR, only("edge_dropout"), np.random.default_rng(6))
    nan = np.isnan(out)
    assert not nan[:, :317].any() and not nan[:, 323:].any()
    frac = nan[:, 318:322].mean()  # 5x5 windows straddling the step
    assert 0.4 < frac < 0.6


def test_thin_parts_drop_out_wide_parts_stay():
    depth = plane(2.0)
    depth[:, 100:103] = 1.0  # 3 px wide: thinner than the 5 px window
    depth[:, 300:330] = 1.0
    out = simulate_kinect(depth, INTR, only("thin_dropout"), np.random.default_rng(7))
    assert np.isnan(out[:, 100:103]).mean() > 0.7
    assert not np.isnan(out[:, 300:330]).any()
    assert not np.isnan(out[:, 150:290]).any()


def test_regional_field_is_smooth_and_unit_variance():
    rng = np.random.default_rng(8)
    fields = np.stack([smooth_field(INTR.shape, 32, rng) for _ in range(20)])
    assert fields.std() == pytest.approx(1.0, rel=0.1)
    assert abs(fields.mean()) < 0.15
    corr = np.corrcoef(fields[:, :, :-4].ravel(), fields[:, :, 4:].ravel())[0, 1]
    assert corr > 0.9


@pytest.mark.parametrize("z, valid", [(0.45, False), (0.55, True), (5.8, True), (6.2, False)])
def test_range_limits(z, valid):
    out = simulate_kinect(plane(z), INTR, KinectParams(), np.random.default_rng(9))
    assert np.isfinite(out).mean() == (1.0 if valid else 0.0)


def test_grazing_surfaces_return_no_depth():
    alpha = np.radians(70.0)  # plane normal tilted 70 deg about the camera's y axis
    normal = np.array([np.sin(alpha), 0.0, np.cos(alpha)])
    u = (np.arange(640) - INTR.cx) / INTR.fx
    v = (np.arange(480) - INTR.cy) / INTR.fy
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], 1.0), axis=-1)
    n_dot_r = rays @ normal
    depth = np.where(n_dot_r > 0, 1.5 / n_dot_r, np.nan).astype(np.float32)
    incidence = np.degrees(np.arccos(np.clip(n_dot_r / np.linalg.norm(rays, axis=-1), -1, 1)))
    out = simulate_kinect(depth, INTR, only("grazing_limit"), np.random.default_rng(0))
    inner = np.s_[2:-2, 2:-2]
    in_range = np.isfinite(depth) & (depth < 10.0)  # the range limit handles the rest
    assert np.isfinite(out[inner][(incidence < 74.0)[inner]]).all()
    assert np.isnan(out[inner][((incidence > 76.0) & in_range)[inner]]).all()
    assert np.count_nonzero(((incidence > 76.0) & in_range)[inner]) > 10_000


def test_all_nan_in_all_nan_out():
    out = simulate_kinect(plane(np.nan), INTR, KinectParams(), np.random.default_rng(0))
    assert out.shape == INTR.shape and out.dtype == np.float32 and np.isnan(out).all()


def test_same_seed_same_frame_other_seed_other_frame():
    scene = step(1.5, 1.0)
    before = scene.copy()
    a = simulate_kinect(scene, INTR, KinectParams(), np.random.default_rng(11))
    np.testing.assert_array_equal(scene, before)  # the input is never modified
    b = simulate_kinect(scene, INTR, KinectParams(), np.random.default_rng(11))
    c = simulate_kinect(scene, INTR, KinectParams(), np.random.default_rng(12))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c, equal_nan=True)


@pytest.mark.parametrize("rng", [None, np.random.RandomState(0), 0])
def test_rng_must_be_a_generator(rng):
    with pytest.raises(InputError, match="rng: expected a seeded numpy.random.Generator"):
        simulate_kinect(plane(1.0), INTR, KinectParams(), rng)


def test_bad_images_are_input_errors():
    with pytest.raises(InputError, match="shape"):
        simulate_kinect(np.ones((10, 10), np.float32), INTR, KinectParams(), np.random.default_rng(0))
    with pytest.raises(InputError, match="<= 0"):
        simulate_kinect(plane(0.0), INTR, KinectParams(), np.random.default_rng(0))


@pytest.mark.parametrize("kwargs, match", [
    ({"min_range_m": 7.0}, "min_range_m < max_range_m"),
    ({"edge_window_px": 4}, "edge_window_px: expected an odd window"),
    ({"baseline_m": -0.1}, r"KinectParams\.baseline_m: input should be greater than 0"),
    ({"edge_dropout_prob": 1.5}, r"KinectParams\.edge_dropout_prob"),
    ({"blur": True}, r"KinectParams\.blur: extra inputs are not permitted"),
])
def test_params_errors_are_config_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        KinectParams(**kwargs)


def test_millimetre_round_trip():
    depth = np.array([[0.5004, np.nan], [3.2, 65.0]], np.float32)
    mm = to_millimetres_u16(depth)
    assert mm.dtype == np.uint16 and mm.tolist() == [[500, 0], [3200, 65000]]
    back = from_millimetres_u16(mm)
    np.testing.assert_allclose(back, [[0.5, np.nan], [3.2, 65.0]], rtol=1e-6)
    with pytest.raises(InputError, match="65.535"):
        to_millimetres_u16(np.array([70.0]))
    with pytest.raises(InputError, match="uint16"):
        from_millimetres_u16(np.array([1.0]))

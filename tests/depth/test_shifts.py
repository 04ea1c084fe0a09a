"""Sensor shifts, the two independent noise recipes and the registration of the frame before
(no renderer needed: planes, steps and boxes whose depths are known)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import ConfigError
from stages.catalogue import load_project_params
from stages.depth.camera import Intrinsics
from stages.depth.container_frame import ContainerBox
from stages.depth.registration import align_before
from stages.depth.sensor_recipes import (
    FankhauserToFParams,
    KhoshelhamElberinkParams,
    fankhauser_tof,
    incidence_deg,
    khoshelham_elberink,
)
from stages.depth.shifts import (
    OccluderShift,
    apply_calibration,
    believed_box,
    believed_intrinsics,
    box_depth,
    draw_calibration,
    draw_motion,
    move,
    occluder_boxes,
    rotation_matrix,
)
from stages.depth.viewpoint import CameraPose
from tests.conftest import write_params

INTR = Intrinsics()
LOOKING_DOWN = CameraPose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 1.5]))  # z forward = world -z


def plane(z: float) -> np.ndarray:
    return np.full(INTR.shape, z, dtype=np.float32)


def test_calibration_scales_and_offsets_every_depth_within_its_bounds():
    rng = np.random.default_rng(0)
    draws = [draw_calibration(0.02, 0.005, rng) for _ in range(2000)]
    scales, offsets = np.array(draws).T
    assert scales.min() >= 0.98 and scales.max() <= 1.02 and np.ptp(scales) > 0.039
    assert np.abs(offsets).max() <= 0.005 and np.ptp(offsets) > 0.0099
    depth = plane(1.2)
    depth[0, 0] = np.nan
    out = apply_calibration(depth, 1.01, 0.002)
    assert out.dtype == np.float32 and np.isnan(out[0, 0])
    assert out[1, 1] == pytest.approx(1.2 * 1.01 + 0.002, abs=1e-6)


def test_rotation_matrix_is_rodrigues_and_motion_stays_within_bounds():
    turn = rotation_matrix(np.array([0.0, 0.0, math.pi / 2]))
    np.testing.assert_allclose(turn @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    translation, rotation = draw_motion(0.01, 1.0, np.random.default_rng(3))
    assert np.abs(translation).max() <= 0.01 and np.abs(rotation).max() <= math.radians(1.0)
    moved = move(LOOKING_DOWN, np.array([0.01, 0.0, 0.0]), np.zeros(3))
    np.testing.assert_allclose(moved.position, [0.01, 0.0, 1.5])
    np.testing.assert_allclose(moved.rotation @ moved.rotation.T, np.eye(3), atol=1e-12)


def test_box_depth_is_the_near_face_and_a_box_holding_the_camera_hides_nothing():
    box = (np.array([0.0, 0.0, 0.5]), np.array([0.1, 0.1, 0.1]))  # top face at z = 0.6: 0.9 m from the camera
    depth = box_depth(LOOKING_DOWN, INTR, [box])
    centre = depth[240, 320]
    assert centre == pytest.approx(0.9, abs=1e-5)
    # 0.2 m wide at 0.9 m: 0.2 / 0.9 * 580 = 129 px across
    across = np.isfinite(depth[240]).sum()
    assert abs(across - 0.2 / 0.9 * INTR.fx) <= 2
    around = (np.array([0.0, 0.0, 1.5]), np.array([0.2, 0.2, 0.2]))
    assert not np.isfinite(box_depth(LOOKING_DOWN, INTR, [around])).any()


def test_the_arm_reaches_in_from_the_side_away_from_the_camera():
    camera = np.array([-1.0, 0.2, 1.0])
    gripper, wrist, forearm = occluder_boxes((0.0, 0.0, 0.3), OccluderShift(arm_length_m=0.6), camera)
    assert gripper[0][2] - gripper[1][2] == pytest.approx(0.3)  # the gripper's bottom at the release point
    assert forearm[0][0] > 0.25 and forearm[1][0] == pytest.approx(0.3)  # along +x, away from the camera at x = -1
    assert forearm[0][2] > wrist[0][2] - wrist[1][2]
    assert len(occluder_boxes((0.0, 0.0, 0.3), OccluderShift(arm_length_m=0.0), camera)) == 2


def test_believed_box_and_intrinsics_stay_within_their_bounds():
    box = ContainerBox(x_m=1.0, y_m=2.0, floor_z_m=0.02, yaw_rad=0.3, inner_x_m=0.4, inner_y_m=0.3, height_m=0.2)
    rng = np.random.default_rng(5)
    for _ in range(200):
        seen = believed_box(box, 0.01, 2.0, rng)
        assert abs(seen.x_m - 1.0) <= 0.01 and abs(seen.y_m - 2.0) <= 0.01
        assert abs(seen.yaw_rad - 0.3) <= math.radians(2.0) + 1e-12
        assert (seen.inner_x_m, seen.height_m) == (box.inner_x_m, box.height_m)
        intr = believed_intrinsics(INTR, 0.02, 5.0, rng)
        assert abs(intr.fx / INTR.fx - 1) <= 0.02 and abs(intr.cy - INTR.cy) <= 5.0
        assert (intr.width, intr.height) == (INTR.width, INTR.height)


def test_khoshelham_elberink_noise_grows_with_the_square_of_depth():
    params = KhoshelhamElberinkParams(resolution_k_per_m=0.0, speckle_prob=0.0)
    for z in (1.0, 2.0, 3.0):
        out = khoshelham_elberink(plane(z), INTR, params, np.random.default_rng(1))
        assert np.nanstd(out) == pytest.approx(1.6e-3 * z * z, rel=0.05)
        assert np.nanmean(out) == pytest.approx(z, abs=1e-3)
    grid = khoshelham_elberink(plane(2.0), INTR, KhoshelhamElberinkParams(), np.random.default_rng(1))
    levels = np.unique(grid[np.isfinite(grid)])
    assert np.diff(levels).min() == pytest.approx(2.8e-3 * 4.0, rel=0.05)  # the r z^2 grid
    assert not np.isfinite(khoshelham_elberink(plane(5.5), INTR, params, np.random.default_rng(1))).any()
    step = plane(1.0)
    step[:, 320:] = 1.5
    edge = khoshelham_elberink(step, INTR, params, np.random.default_rng(1))
    assert np.isnan(edge[:, 319:321]).all() and np.isfinite(edge[:, 300]).all()  # no return at the discontinuity


def test_fankhauser_tof_noise_follows_depth_and_incidence():
    params = FankhauserToFParams(lateral_sigma_px=0.0, speckle_prob=0.0)
    z = 2.0
    out = fankhauser_tof(plane(z), INTR, params, np.random.default_rng(2))
    centre = out[200:280, 280:360]  # incidence near 0: sigma = 1.5 - 0.5 z + 0.3 z^2 mm
    assert np.std(centre) == pytest.approx(1e-3 * (1.5 - 0.5 * z + 0.3 * z * z), rel=0.1)
    assert not np.isfinite(fankhauser_tof(plane(4.8), INTR, params, np.random.default_rng(2))).any()
    # a plane seen at 60 degrees: the incidence is measured from the depth, and the noise is larger
    v = np.arange(INTR.height, dtype=np.float32)[:, None]
    slope = math.tan(math.radians(60))
    tilted = (1.5 / (1 - slope * (v - INTR.cy) / INTR.fy)).astype(np.float32) * np.ones(INTR.shape, np.float32)
    tilted[tilted <= 0] = np.nan
    theta = incidence_deg(tilted, INTR)
    assert np.nanmedian(theta[200:280, 300:340]) == pytest.approx(60, abs=2)
    noisy = fankhauser_tof(tilted, INTR, params, np.random.default_rng(2))
    assert np.nanstd((noisy - tilted)[230:250, 280:360]) > np.std(centre)


def test_ecc_registration_undoes_a_small_camera_motion():
    rng = np.random.default_rng(0)
    after = np.zeros((128, 128), np.float32)
    after[30:70, 40:90] = 200.0
    after[80:110, 20:50] = 120.0
    after += rng.normal(0, 1.0, after.shape).astype(np.float32)
    after = np.clip(after, 1, None)
    shifted = np.roll(np.roll(after, 3, axis=0), -2, axis=1)
    aligned = align_before(after, shifted)
    inner = (slice(10, -10), slice(10, -10))
    assert np.abs(aligned - after)[inner].mean() < 0.25 * np.abs(shifted - after)[inner].mean()
    assert np.array_equal(align_before(after, np.zeros_like(after)), np.zeros_like(after))  # nothing to align


def test_evaluate_shifts_out_of_range_fail_naming_the_key(tmp_path):
    write_params(tmp_path)
    with pytest.raises(ConfigError, match=r"evaluate\.shifts\.calibration = .*scale_share: input should be less than "
                                          r"or equal to 0\.2; got 0\.5"):
        load_project_params(tmp_path / "params.yaml", ["evaluate.shifts.calibration.scale_share=0.5"])
    with pytest.raises(ConfigError, match="other than 'clean'"):
        load_project_params(tmp_path / "params.yaml", ["evaluate.shifts.clean={kind: calibration}"])
    with pytest.raises(ConfigError, match=r"evaluate\.shifts\.blur.*'calibration', 'noise'"):
        load_project_params(tmp_path / "params.yaml", ["evaluate.shifts.blur={kind: blur}"])
    with pytest.raises(ConfigError, match=r"evaluate\.shifts\.khoshelham_elberink.*recipe"):
        load_project_params(tmp_path / "params.yaml", ["evaluate.shifts.khoshelham_elberink.recipe=kinect_v3"])
    off = load_project_params(tmp_path / "params.yaml", ["evaluate.shifts.calibration.enabled=false"])
    assert "calibration" not in off.evaluate.enabled_shifts() and "intrinsics" in off.evaluate.enabled_shifts()

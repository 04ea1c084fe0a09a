"""The patch-fit protocol on real Kinect v1 frames, and the sensor model against them.

Data: shared/real-depth/tum-fr2-desk (TUM RGB-D fr2/desk, CC BY 4.0), a sibling of the
repository root (or inside it); the tests skip when it is absent.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stages.depth.camera import Intrinsics
from stages.depth.kinect import simulate_kinect
from stages.depth.kinect_params import KinectParams
from stages.depth.patch_stats import README_BINS_M, fit_patches, median_sigma_by_depth, quantisation_step

_REPO = Path(__file__).resolve().parents[2]
_CANDIDATES = [_REPO.parent / "shared" / "real-depth", _REPO / "shared" / "real-depth"]
REAL_DIR = next((p / "tum-fr2-desk" for p in _CANDIDATES if (p / "tum-fr2-desk").is_dir()), None)
pytestmark = pytest.mark.skipif(
    REAL_DIR is None, reason=f"real Kinect frames not found (looked for {[str(p) for p in _CANDIDATES]})"
)

TUM_INTRINSICS = dict(fx=520.9, fy=521.0, cx=325.1, cy=249.7)  # README: RGB-registered fr2
# README: median patch-fit sigma (m) per depth bin, both frames together.
README_SIGMA_M = (0.00180, 0.00264, 0.00366, 0.00530)
README_STEP_COEFF = 2.85e-3  # distinct depths spaced by about 2.85e-3 z^2 m
STEP_BANDS_M = ((0.95, 1.05), (1.45, 1.55), (2.9, 3.1))

# Tolerances: the protocol re-implemented on the same frames must reproduce the
# README's figures (they are quoted to 3 significant digits): 2 %. The quantisation law
# is quoted as "about": 10 %. The synthetic planes face the camera while real patches
# mix orientations: 35 %.
PROTOCOL_RTOL, STEP_RTOL, SYNTHETIC_RTOL = 0.02, 0.10, 0.35


@pytest.fixture(scope="module")
def real_frames() -> list[np.ndarray]:
    frames = []
    for name in ("1_depth.png", "2_depth.png"):
        raw = cv2.imread(str(REAL_DIR / name), cv2.IMREAD_UNCHANGED)
        assert raw is not None and raw.dtype == np.uint16 and raw.shape == (480, 640), name
        depth = raw.astype(np.float32) / np.float32(5000.0)  # TUM: metres = value / 5000
        depth[raw == 0] = np.nan
        frames.append(depth)
    return frames


@pytest.fixture(scope="module")
def synthetic_patch_sigma() -> list[float]:
    """Median patch-fit sigma of synthetic planes spread over each README bin."""
    intr, params, rng = Intrinsics(), KinectParams(), np.random.default_rng(20)
    out = []
    for lo, hi in README_BINS_M:
        fits = [fit_patches(simulate_kinect(np.full(intr.shape, z, np.float32), intr, params, rng), intr)
                for z in np.linspace(lo, hi, 4, endpoint=False) + (hi - lo) / 8]
        out.append(median_sigma_by_depth(fits, [(lo, hi)])[0]["median_sigma_m"])
    return out


def test_patch_fit_reproduces_readme_figures(real_frames):
    intr = Intrinsics(**TUM_INTRINSICS)
    bins = median_sigma_by_depth([fit_patches(f, intr) for f in real_frames])
    for got, want in zip(bins, README_SIGMA_M):
        assert got["n_patches"] >= 50
        assert got["median_sigma_m"] == pytest.approx(want, rel=PROTOCOL_RTOL), got


def test_real_quantisation_step_follows_z_squared(real_frames):
    values = np.concatenate([f.ravel() for f in real_frames])
    for band in STEP_BANDS_M:
        z_mid = sum(band) / 2
        assert quantisation_step(values, band) / z_mid**2 == pytest.approx(README_STEP_COEFF, rel=STEP_RTOL)


def test_real_frames_invalid_fraction_is_about_a_third(real_frames):
    for frame in real_frames:
        assert 0.25 < np.isnan(frame).mean() < 0.40


def test_synthetic_planes_match_real_patch_fit(synthetic_patch_sigma):
    for got, want in zip(synthetic_patch_sigma, README_SIGMA_M):
        assert got == pytest.approx(want, rel=SYNTHETIC_RTOL)


def test_synthetic_quantisation_matches_real(real_frames):
    values = np.concatenate([f.ravel() for f in real_frames])
    intr, rng = Intrinsics(), np.random.default_rng(21)
    for band in STEP_BANDS_M:
        z_mid = sum(band) / 2
        real = quantisation_step(values, band)
        synthetic = quantisation_step(simulate_kinect(np.full(intr.shape, z_mid, np.float32), intr, KinectParams(), rng))
        assert synthetic == pytest.approx(real, rel=STEP_RTOL)

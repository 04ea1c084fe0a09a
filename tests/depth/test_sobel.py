"""Sobel channels: SPEC A6's kernels and signs, normalisation about half the bit depth, the raw-depth variant."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import convolve2d

from pipeline.errors import InputError
from stages.depth.sobel import CHANNELS, RAW_DEPTH_INPUT, SOBEL_INPUT, SOBEL_X, SOBEL_Y, network_channels, sobel


def ramp(slope_u: float, slope_v: float, shape=(32, 40)) -> np.ndarray:
    v, u = np.mgrid[: shape[0], : shape[1]]
    return (100 + slope_u * u + slope_v * v).astype(np.uint8)  # stays within 0 .. 255


def test_gradients_are_spec_a6_convolutions():
    image = np.random.default_rng(0).integers(0, 256, size=(24, 30)).astype(np.uint8)
    gx, gy = sobel(image)
    # SPEC A6 writes G = K * I with * a true convolution; compare away from the border.
    ref_x = convolve2d(image.astype(float), SOBEL_X, mode="valid")
    ref_y = convolve2d(image.astype(float), SOBEL_Y, mode="valid")
    assert np.array_equal(gx[1:-1, 1:-1], ref_x.astype(np.float32))
    assert np.array_equal(gy[1:-1, 1:-1], ref_y.astype(np.float32))


def test_signs_on_ramps():
    gx, gy = sobel(ramp(2, 0))  # intensity grows to the right (+u)
    assert np.all(gx[1:-1, 1:-1] == 16) and np.all(gy == 0)  # 8 x slope
    gx, gy = sobel(ramp(0, 3))  # grows downwards (+v)
    assert np.all(gy[1:-1, 1:-1] == 24) and np.all(gx == 0)
    gx, gy = sobel(ramp(-1, -1))
    assert np.all(gx[1:-1, 1:-1] == -8) and np.all(gy[1:-1, 1:-1] == -8)


def test_channels_are_normalised_about_half_the_bit_depth():
    flat = np.full((16, 16), 100, dtype=np.uint8)
    x = network_channels(flat, 8)
    assert x.shape == (3, 16, 16) and x.dtype == np.float32
    assert np.all(x[0] == 0) and np.all(x[1] == 0)  # no gradient: value h, normalised 0
    assert np.all(x[2] == -1.0)  # zero magnitude: value 0, normalised -1
    x = network_channels(ramp(2, 0), 8)
    assert np.allclose(x[0][1:-1, 1:-1], 16 / (8 * 128))  # G / (8 h)
    assert np.allclose(x[2][1:-1, 1:-1], 16 / (4 * np.sqrt(2) * 128) - 1)
    # The extreme step of a B-bit image stays within [-1, 1].
    for bits in (8, 12, 16):
        top = (1 << bits) - 1
        step = np.zeros((8, 8), dtype=np.uint16)
        step[:, 4:] = top
        step[4:, :] = top
        x = network_channels(step, bits)
        assert x.min() >= -1.0 and x.max() <= 1.0
        assert x[0].max() == pytest.approx(4 * top / (8 * (1 << (bits - 1))))


def test_raw_depth_variant_replaces_the_magnitude():
    image = ramp(1, 2)
    sob, raw = network_channels(image, 8, SOBEL_INPUT), network_channels(image, 8, RAW_DEPTH_INPUT)
    assert np.array_equal(sob[:2], raw[:2])
    assert np.allclose(raw[2], image.astype(np.float32) / 128 - 1)
    assert not np.allclose(sob[2], raw[2])


def test_any_subset_of_channels_in_the_order_asked():
    image = ramp(1, 2)
    every = network_channels(image, 8, CHANNELS, before=image)
    assert every.shape == (5, 32, 40)
    picked = network_channels(image, 8, ("depth", "gx"))
    assert np.array_equal(picked[0], every[3]) and np.array_equal(picked[1], every[0])


def test_change_is_the_height_change_since_the_frame_before():
    before = ramp(1, 2)
    after = before.copy()
    after[10:14, 5:9] += 51  # an object 51 levels high appeared there
    change = network_channels(after, 8, ("change",), before=before)[0]
    assert np.allclose(change[10:14, 5:9], 51 / 255) and np.count_nonzero(change) == 16
    assert np.all(network_channels(before, 8, ("change",), before=before) == 0)  # nothing changed: 0
    removed = network_channels(before, 8, ("change",), before=after)[0]
    assert np.allclose(removed[10:14, 5:9], -51 / 255)
    with pytest.raises(InputError, match="channel 'change': expected the bitmap before the release"):
        network_channels(after, 8, ("gx", "change"))
    with pytest.raises(InputError, match="of shape"):
        network_channels(after, 8, ("change",), before=before[:4])


def test_bad_inputs():
    with pytest.raises(InputError, match="bit_depth"):
        network_channels(np.zeros((4, 4), np.uint8), 17)
    with pytest.raises(InputError, match="2\\^4 - 1"):
        network_channels(np.full((4, 4), 200, np.uint8), 4)
    with pytest.raises(InputError, match="channels: expected distinct names"):
        network_channels(np.zeros((4, 4), np.uint8), 8, ("gx", "rgb"))
    with pytest.raises(InputError, match="channels: expected distinct names"):
        network_channels(np.zeros((4, 4), np.uint8), 8, ("gx", "gx", "depth"))
    with pytest.raises(InputError, match="2-D"):
        sobel(np.zeros((2, 4, 4)))

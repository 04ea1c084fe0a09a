"""Network input channels of a B-bit height bitmap: Sobel Gx, Gy and magnitude (SPEC A6).

SPEC A6 writes the operators as convolutions (``*``) of the bitmap I_m with

    G_x = [[+1, 0, -1], [+2, 0, -2], [+1, 0, -1]] * I_m
    G_y = [[+1, +2, +1], [0, 0, 0], [-1, -2, -1]] * I_m

A convolution flips its kernel, so G_x is the right neighbour column minus the left one
and G_y the row below minus the row above: both are positive where the intensity grows
along +u (right) and +v (down). ``cv2.Sobel`` with ``ksize=3`` correlates with exactly
the flipped kernels, so it computes these (the test suite checks the signs against
``scipy.signal.convolve2d`` with the SPEC kernels on a ramp). Borders replicate the
edge pixels, so the image border is not an edge.

Normalisation about half the bit depth: with M = 2^B - 1 and h = 2^(B-1), every channel
is first brought to the B-bit range, then mapped to ``(value - h) / h``, in [-1, 1]:

- Gx, Gy: value = h + G / 8 (|G| <= 4 M, so value stays within [0, 2h]; 0 gradient -> 0.0);
- magnitude: value = sqrt(Gx^2 + Gy^2) / (4 sqrt 2), in [0, M] (0 gradient -> -1.0);
- depth: value = I_m itself (table height -> -1.0);
- change: value = h + (I_m - I_before) / 2, with I_before the bitmap of the same view just
  before the release (normalised: (I_m - I_before) / M; no change -> 0.0). What the
  placement changed: the released object, and whatever it pushed.

A model's input is some of these: ``gx, gy, magnitude`` by default (SPEC A6), ``gx, gy,
depth`` for the raw-depth variant of the thesis's stacking task (A3), and ``change`` for
the YCB tasks, whose camera also saw the scene before the placement. The variant transferred
worse to real images because it loses the invariance of gradients to systematic depth
offsets, so Sobel magnitude is the default.
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np

from pipeline.errors import InputError

Channel = Literal["gx", "gy", "magnitude", "depth", "change", "container_distance"]
CHANNELS: tuple[str, ...] = ("gx", "gy", "magnitude", "depth", "change")  # every channel this module computes
# ... and every input channel a model may read: container_distance comes from the metric
# depth and the container's box (stages/depth/container_frame.py), not from the bitmap.
INPUT_CHANNELS: tuple[str, ...] = (*CHANNELS, "container_distance")
NEEDS_BEFORE = "change"  # the channel that needs the bitmap from before the release
SOBEL_INPUT: tuple[str, ...] = ("gx", "gy", "magnitude")  # SPEC A6's input, the default
RAW_DEPTH_INPUT: tuple[str, ...] = ("gx", "gy", "depth")  # SPEC A6's stacking variant

# SPEC A6's kernels, as convolution kernels (for reference and the tests).
SOBEL_X = np.array([[1, 0, -1], [2, 0, -2], [1, 0, -1]], dtype=np.float32)
SOBEL_Y = np.array([[1, 2, 1], [0, 0, 0], [-1, -2, -1]], dtype=np.float32)


def sobel(bitmap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SPEC A6's G_x and G_y of a bitmap, float32, in intensity units (module docstring)."""
    image = np.asarray(bitmap)
    if image.ndim != 2:
        raise InputError(f"bitmap: expected a 2-D (height, width) image, got shape {image.shape}")
    image = image.astype(np.float32, copy=False)
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    return gx, gy


def network_channels(bitmap: np.ndarray, bit_depth: int, channels: tuple[str, ...] = SOBEL_INPUT,
                     before: np.ndarray | None = None) -> np.ndarray:
    """Input channels of a B-bit bitmap, normalised about half the bit depth.

    Args:
        bitmap: (height, width) integer intensities 0 .. 2^B - 1 (heights, see
            :mod:`stages.depth.bitmap`).
        bit_depth: B, in 2 .. 16.
        channels: Names from :data:`CHANNELS`, in the order wanted (default: Gx, Gy, magnitude).
        before: The bitmap of the same view (same crop) just before the release; needed
            for ``change`` only.

    Returns:
        float32 (len(channels), height, width), each channel in [-1, 1].

    Raises:
        InputError: A bit depth outside 2 .. 16, an unknown or repeated channel, a bitmap
            value above 2^B - 1, or ``change`` without a ``before`` bitmap of the same shape.
    """
    if not 2 <= bit_depth <= 16:
        raise InputError(f"bit_depth: expected 2 .. 16, got {bit_depth!r}")
    unknown = [c for c in channels if c not in CHANNELS]
    if unknown or not channels or len(set(channels)) != len(channels):
        raise InputError(f"channels: expected distinct names from {list(CHANNELS)}, got {list(channels)}")
    image = np.asarray(bitmap)
    max_value = (1 << bit_depth) - 1
    if image.size and int(image.max()) > max_value:
        raise InputError(f"bitmap: expected intensities <= 2^{bit_depth} - 1 = {max_value}, got {int(image.max())}")
    if NEEDS_BEFORE in channels and (before is None or np.shape(before) != image.shape):
        raise InputError(f"channel {NEEDS_BEFORE!r}: expected the bitmap before the release, of shape {image.shape}, "
                         f"got {None if before is None else np.shape(before)}")
    half = float(1 << (bit_depth - 1))
    gx, gy = sobel(image)
    out = np.empty((len(channels),) + image.shape, dtype=np.float32)
    for k, name in enumerate(channels):
        if name in ("gx", "gy"):  # (h + G / 8 - h) / h = G / (8 h)
            np.multiply(gx if name == "gx" else gy, np.float32(1.0 / (8.0 * half)), out=out[k])
            continue
        if name == NEEDS_BEFORE:
            np.subtract(image, before, out=out[k], dtype=np.float32)
            out[k] *= np.float32(1.0 / max_value)
            continue
        if name == "magnitude":
            # numpy, not cv2.magnitude: OpenCV's result differed in the last bit between
            # processes (a dask worker and the client), and the dataset must not.
            magnitude = np.sqrt(gx * gx + gy * gy)
            np.multiply(magnitude, np.float32(1.0 / (4.0 * math.sqrt(2.0) * half)), out=out[k])
        else:
            out[k] = image.astype(np.float32) * np.float32(1.0 / half)
        out[k] -= np.float32(1.0)
    return out

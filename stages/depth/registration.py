"""The frame before the release aligned to the frame after, so that their difference (the
``change`` channel) shows what the placement changed and not how the camera moved.

Both frames are height bitmaps of the same crop. The Euclidean motion (a rotation and a
translation in the image) that maps the frame before onto the frame after is found by
OpenCV's enhanced correlation coefficient maximisation (Evangelidis and Psarakis, PAMI
2008) over the pixels that hold a height in both; the placement itself changes a small
part of the crop, which the correlation tolerates. When the iteration does not converge
the frame before is kept as it is.
"""

from __future__ import annotations

import cv2
import numpy as np

ITERATIONS = 60
EPSILON = 1e-5


def align_before(after: np.ndarray, before: np.ndarray) -> np.ndarray:
    """``before`` warped onto ``after`` (same shape and dtype), or ``before`` itself when no
    motion is found."""
    a = after.astype(np.float32)
    b = before.astype(np.float32)
    mask = ((a > 0) & (b > 0)).astype(np.uint8)
    if mask.sum() < 0.05 * mask.size:
        return before
    warp = np.eye(2, 3, dtype=np.float32)
    try:
        _, warp = cv2.findTransformECC(a, b, warp, cv2.MOTION_EUCLIDEAN,
                                       (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, ITERATIONS, EPSILON), mask, 5)
    except cv2.error:
        return before
    height, width = before.shape
    aligned = cv2.warpAffine(b, warp, (width, height), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.rint(aligned).astype(before.dtype) if np.issubdtype(before.dtype, np.integer) else aligned.astype(before.dtype)

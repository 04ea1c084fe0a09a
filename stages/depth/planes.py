"""Ground-plane removal by RANSAC (SPEC A5).

The plane ``a x + b y + c z + d = 0`` is fitted in the camera frame (metres, OpenCV
axes, see :mod:`stages.depth.camera`) by RANSAC on a seeded random subsample of the
back-projected points, refined by least squares on its inliers, and then every pixel
within ``distance_threshold_m`` of it is set to NaN. The normal is scaled to unit
length and oriented towards the camera (d > 0), so ``d`` is the camera's height above
the plane.

The RANSAC is a few vectorised lines here rather than Open3D's ``segment_plane``:
Open3D draws its hypotheses in a parallel loop from a process-global generator, and
even reseeded before every call it returned other planes from run to run (Open3D issue
7270). Two fresh ``make repro`` runs on one machine differed in 169 of the 10,000
cuboid frames that way. Here every hypothesis comes from the generator seeded with
``params.seed``, so a frame is the same bytes on every run, whatever the threads.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydantic import Field

from pipeline.errors import InputError
from stages.depth.camera import Intrinsics, ParamsModel, check_depth_image, pixel_rays

Plane = tuple[float, float, float, float]
_DISTANCE_BLOCK = 1_000_000  # point-hypothesis distances computed at once (8 MB)
# Fewer depths than this and a frame's own plane fit is not trusted (a frame before the
# release mostly hidden by the robot's arm): its heights are taken from another frame's plane.
MIN_PLANE_PIXELS = 500


class PlaneRemovalParams(ParamsModel):
    """Parameters of ground-plane removal.

    Attributes:
        enabled: Off returns the depth unchanged (SPEC A5: used for the cuboid task only).
        distance_threshold_m: Points within this distance of the plane are removed
            and count as RANSAC inliers, metres.
        ransac_n: Points per RANSAC hypothesis.
        iterations: RANSAC iterations.
        seed: Seed of the subsample and of the RANSAC hypotheses.
        max_fit_points: Size of the random subsample the plane is fitted on.
        refine_iterations: Least-squares refits on the subsample's inliers.
    """

    enabled: bool = True
    distance_threshold_m: float = Field(0.02, gt=0.0, le=1.0)
    ransac_n: int = Field(3, ge=3, le=1000)
    iterations: int = Field(200, ge=1, le=1_000_000)
    seed: int = Field(0, ge=0, le=2**31 - 1)
    max_fit_points: int = Field(5000, ge=10, le=10_000_000)
    refine_iterations: int = Field(3, ge=0, le=20)


class PlaneRemovalResult(NamedTuple):
    """Output of :func:`remove_ground_plane`.

    Attributes:
        depth_m: float32 (height, width) depth in metres with the plane's pixels NaN.
        plane: ``(a, b, c, d)`` in the camera frame, unit normal towards the camera,
            or None when removal is disabled.
        plane_mask: bool (height, width), True where a pixel was removed.
    """

    depth_m: np.ndarray
    plane: Plane | None
    plane_mask: np.ndarray


def _least_squares_plane(points: np.ndarray) -> np.ndarray:
    """Total-least-squares plane (unit normal, d) through (n, 3) points, float64."""
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = vt[-1]
    return np.append(normal, -normal @ centroid)


def _orient(plane: np.ndarray) -> Plane:
    """Unit normal, pointing to the camera side (d >= 0)."""
    plane = plane / np.linalg.norm(plane[:3])
    if plane[3] < 0:
        plane = -plane
    return tuple(float(x) for x in plane)  # type: ignore[return-value]


def _ransac_plane(points: np.ndarray, params: PlaneRemovalParams, rng: np.random.Generator) -> np.ndarray:
    """The hypothesis with the most inliers among ``params.iterations`` (the first on a tie).

    Each hypothesis is the total-least-squares plane of ``ransac_n`` points drawn from
    ``rng`` (with replacement: a sample with a repeated or collinear point spans no
    plane and counts for nothing). Returns ``(unit normal, d)``, float64.
    """
    samples = points[rng.integers(0, len(points), size=(params.iterations, params.ransac_n))]
    centred = samples - samples.mean(axis=1, keepdims=True)
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    normals = vt[:, -1, :]  # (iterations, 3): the direction of least spread
    offsets = -np.einsum("ij,ij->i", normals, samples.mean(axis=1))
    spans_plane = singular[:, 1] > 1e-9 * max(float(np.abs(points).max()), 1.0)
    inliers = np.empty(len(normals), dtype=np.int64)
    # Distances of every point to a block of hypotheses at a time (a few MB), elementwise:
    # a BLAS product of this shape may start threads that only contend with the other worker.
    block = max(1, _DISTANCE_BLOCK // len(points))
    for start in range(0, len(normals), block):
        n, d = normals[start:start + block], offsets[start:start + block]
        distance = points[:, 0:1] * n[:, 0] + d
        distance += points[:, 1:2] * n[:, 1]
        distance += points[:, 2:3] * n[:, 2]
        inliers[start:start + block] = np.count_nonzero(np.abs(distance, out=distance) < params.distance_threshold_m, axis=0)
    inliers[~spans_plane] = -1
    best = int(np.argmax(inliers))
    if inliers[best] < 0:
        return _least_squares_plane(points)  # every sample degenerate: fall back on all points
    return np.append(normals[best], offsets[best])


def fit_plane(depth_m: np.ndarray, intrinsics: Intrinsics, params: PlaneRemovalParams) -> Plane:
    """Dominant plane of a depth image by RANSAC on a seeded subsample.

    Args:
        depth_m: (height, width) depth in metres, NaN for invalid pixels.
        intrinsics: Camera intrinsics (pixels).
        params: RANSAC parameters.

    Returns:
        ``(a, b, c, d)``, camera frame, metres, unit normal towards the camera.

    Raises:
        InputError: The frame has fewer valid pixels than ``ransac_n`` (for example it
            sees nothing at all).
    """
    return _fit_plane(check_depth_image(depth_m, intrinsics), intrinsics, params)


def fit_plane_strided(depth_m: np.ndarray, intrinsics: Intrinsics, params: PlaneRemovalParams, stride_px: int) -> Plane:
    """:func:`fit_plane` on every ``stride_px``-th pixel of each row and column: the same plane
    (camera frame) from the pixels of a coarser grid, whose intrinsics are the image's scaled
    (pixel ``u`` of the grid is pixel ``stride * u`` of the image)."""
    if stride_px == 1:
        return fit_plane(depth_m, intrinsics, params)
    depth = check_depth_image(depth_m, intrinsics)[::stride_px, ::stride_px]
    grid = Intrinsics(width=depth.shape[1], height=depth.shape[0], fx=intrinsics.fx / stride_px,
                      fy=intrinsics.fy / stride_px, cx=intrinsics.cx / stride_px, cy=intrinsics.cy / stride_px)
    return _fit_plane(np.ascontiguousarray(depth), grid, params)


def _fit_plane(depth: np.ndarray, intrinsics: Intrinsics, params: PlaneRemovalParams) -> Plane:
    """:func:`fit_plane` on an already checked float32 depth image."""
    valid = np.flatnonzero(np.isfinite(depth))
    if valid.size < max(params.ransac_n, 3):
        raise InputError(
            f"depth_m: expected at least {max(params.ransac_n, 3)} valid pixels to fit a ground plane, "
            f"got {valid.size} (the camera sees nothing; check its pose and the scene)"
        )
    rng = np.random.default_rng(params.seed)
    if valid.size > params.max_fit_points:
        valid = rng.choice(valid, size=params.max_fit_points, replace=False)
    points = (pixel_rays(intrinsics).reshape(-1, 3)[valid] * depth.ravel()[valid, None]).astype(np.float64)
    plane = _ransac_plane(points, params, rng)
    for _ in range(params.refine_iterations):
        inliers = np.abs(points @ plane[:3] + plane[3]) < params.distance_threshold_m
        if np.count_nonzero(inliers) < 3:
            break
        refined = _least_squares_plane(points[inliers])
        if refined @ plane < 0:
            refined = -refined
        if np.allclose(refined, plane, rtol=0.0, atol=1e-12):
            break
        plane = refined
    return _orient(plane)


def plane_distance(depth_m: np.ndarray, intrinsics: Intrinsics, plane: Plane) -> np.ndarray:
    """Signed distance of every pixel's point to the plane, metres (NaN if invalid).

    A point is ``z * ray``, so ``n . p + d = z (n . ray) + d``.
    """
    return _plane_distance(check_depth_image(depth_m, intrinsics), intrinsics, plane)


def _plane_distance(depth: np.ndarray, intrinsics: Intrinsics, plane: Plane) -> np.ndarray:
    """:func:`plane_distance` on an already checked float32 depth image."""
    a, b, c, d = plane
    # n . ray = a x(u) + b y(v) + c is separable: one row vector plus one column vector.
    x = (np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx
    y = (np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy
    along = (a * x + c).astype(np.float32)[None, :] + (b * y).astype(np.float32)[:, None]
    along *= depth
    along += np.float32(d)
    return along


def remove_ground_plane(
    depth_m: np.ndarray, intrinsics: Intrinsics, params: PlaneRemovalParams
) -> PlaneRemovalResult:
    """Set to NaN every pixel within ``distance_threshold_m`` of the dominant plane.

    Args:
        depth_m: (height, width) depth in metres, NaN for invalid pixels.
        intrinsics: Camera intrinsics (pixels).
        params: Plane-removal parameters.

    Returns:
        The depth without the plane, the plane and the removed-pixel mask.

    Raises:
        InputError: The frame sees nothing (see :func:`fit_plane`).
    """
    depth = check_depth_image(depth_m, intrinsics)
    if not params.enabled:
        return PlaneRemovalResult(depth.copy(), None, np.zeros(depth.shape, dtype=bool))
    plane = _fit_plane(depth, intrinsics, params)
    dist = _plane_distance(depth, intrinsics, plane)
    with np.errstate(invalid="ignore"):
        mask = np.abs(dist, out=dist) < np.float32(params.distance_threshold_m)
    return PlaneRemovalResult(np.where(mask, np.float32(np.nan), depth), plane, mask)

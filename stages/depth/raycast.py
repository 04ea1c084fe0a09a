"""Pixel-wise ray casting of a MuJoCo scene: ideal depth and an instance mask.

Every pixel's ray ``((u - cx) / fx, (v - cy) / fy, 1)`` (camera frame, unit z, see
:mod:`stages.depth.camera`) is intersected with the scene. The hit distance is in units
of the ray vector, and the vector has unit z in the camera frame, so that distance *is*
the depth z.

Two casters answer the rays. ``backend="embree"`` (the default) hands scenes of planes,
boxes and meshes to :mod:`stages.depth.triangle_caster` (Embree, through Open3D), with
planes in closed form here; it finds MuJoCo's hits (depths within micrometres) at less
than half the cost on the YCB meshes. Scenes with curved primitives, and
``backend="mujoco"``, go through ``mujoco.mj_multiRay``.

Speed (a documented choice): with ``step_px = s > 1`` only every s-th pixel of every
s-th row is sampled first: planes (the ground) in closed form, and the samples inside the
projected bounding boxes of the other geoms through the caster, with a face number per
hit. A cell of s x s pixels whose four corner samples hit the same face of the same geom
sees one planar face; there the inverse depth 1/z, which is linear in (u, v) on a plane,
is interpolated bilinearly, which is exact. Every pixel of every other cell (silhouettes,
creases, mesh triangles smaller than a cell, the last rows and columns) is cast. The
images are exact except where a feature narrower than s pixels slips between the four
corner samples of a cell; at the default s = 3 that is a feature under 3 px (8 mm at
1.6 m), below the Kinect's own resolution (its matching window is about 9 px), and only a
small share of the rays is cast (docs/performance.md, "Measured choices").
The test suite compares s = 2 and 3 with s = 1 (every ray cast), and the two casters.

Instance mask (uint8, :mod:`schemas.depth`): 0 nothing hit, 1 ground (geom ``ground``),
2 container (geoms ``container/<part>`` or of body ``container``), 3 + i object i (geoms
of body ``o<i>``).
"""

from __future__ import annotations

import re
from typing import NamedTuple

import mujoco
import numpy as np

from pipeline.errors import InputError
from schemas.depth import MASK_CONTAINER, MASK_FIRST_OBJECT, MASK_GROUND
from stages.depth.camera import Intrinsics, pixel_rays
from stages.depth.triangle_caster import triangle_caster
from stages.depth.viewpoint import CameraPose

_OBJECT_BODY = re.compile(r"o(\d+)$")
RAYCASTERS = ("embree", "mujoco")
_NO_SAMPLE = -2  # geom id of the padding beyond the last coarse row / column
_NEAR_M = 1e-3  # bounding-box corners nearer than this count as behind the camera
_NORMAL_TOL = 1e-9  # MuJoCo gives one face the same normal to the last bits; this only absorbs rounding
# Weights that fold a unit normal into one number: two different faces of a geom (whose
# normals differ by at least 90 degrees) cannot fold to within _NORMAL_TOL of each other
# unless their difference is orthogonal to the weights, which these irrational weights
# make a measure-zero coincidence.
_NORMAL_KEY = np.array([1.0, np.pi, np.e])


class RayCast(NamedTuple):
    """Output of :func:`raycast`.

    Attributes:
        depth_m: float32 (height, width) depth z in metres, camera frame; NaN where the
            ray hits nothing within ``max_depth_m``.
        mask: uint8 (height, width) instance ids (module docstring).
        rays_cast: How many rays went through the caster (MuJoCo's or Embree's).
    """

    depth_m: np.ndarray
    mask: np.ndarray
    rays_cast: int


def geom_labels(model: mujoco.MjModel) -> np.ndarray:
    """Instance id of every geom (uint8, indexed by geom id), plus a last entry 0 for "no geom".

    Raises:
        InputError: A geom that is none of ground, container or object (the task
            contract of :class:`stages.tasks.base.Task`), or an object index that does
            not fit the uint8 mask.
    """
    labels = np.zeros(model.ngeom + 1, dtype=np.uint8)  # labels[-1]: geom id -1, nothing hit
    for g in range(model.ngeom):
        name = model.geom(g).name
        body = model.body(int(model.geom_bodyid[g])).name
        match = _OBJECT_BODY.match(body)
        if name == "ground":
            labels[g] = MASK_GROUND
        elif name.startswith("container/") or body == "container":
            labels[g] = MASK_CONTAINER
        elif match and MASK_FIRST_OBJECT + int(match.group(1)) <= 255:
            labels[g] = MASK_FIRST_OBJECT + int(match.group(1))
        else:
            raise InputError(
                f"scene geom {name or g!r} (body {body!r}): expected 'ground', 'container/<part>' or a geom of "
                f"body 'o<i>' with i <= {255 - MASK_FIRST_OBJECT}, to label it in the instance mask"
            )
    return labels


class _MujocoCaster:
    """``mj_multiRay`` from the camera centre of ``pose``: every geom type, planes included."""

    includes_planes = True

    def __init__(self, model, data, pose: CameraPose, cutoff_m: float):
        self.model, self.data, self.pose, self.cutoff_m = model, data, pose, cutoff_m

    def cast(self, rays_cam: np.ndarray, max_depth_m: float, faces: bool = True):
        """Geom ids (-1: none), depths (inf: none) and face keys (:func:`_face_key`; None
        without ``faces``) of (n, 3) unit-z camera-frame rays. ``cutoff_m`` lets MuJoCo skip
        geoms farther than that from the camera."""
        n = rays_cam.shape[0]
        geom = np.empty(n, dtype=np.int32)
        dist = np.empty(n, dtype=np.float64)
        normal = np.zeros(3 * n, dtype=np.float64) if faces else None
        if n:
            # Elementwise rather than a BLAS matmul: for tall (n, 3) x (3, 3) products OpenBLAS
            # may start threads, which only contend with the other worker on a small machine.
            vec = np.empty((n, 3), dtype=np.float64)
            x, y = rays_cam[:, 0], rays_cam[:, 1]  # z is 1
            for k in range(3):
                r = self.pose.rotation[k]
                np.add(r[0] * x, r[1] * y + r[2], out=vec[:, k])
            # geomgroup None: every group; flg_static 1: the container is static; bodyexclude -1: none.
            mujoco.mj_multiRay(self.model, self.data, self.pose.position, vec.ravel(), None, 1, -1, geom, dist, normal, n,
                               self.cutoff_m)
        missed = (geom < 0) | (dist > max_depth_m)
        geom[missed] = -1
        dist[missed] = np.inf
        return geom, dist, (np.where(geom >= 0, _face_key(normal.reshape(n, 3)), 0.0) if faces else None)


def _caster(model, data, pose: CameraPose, cutoff_m: float, backend: str):
    """The ray caster of ``backend``: ``embree`` (:mod:`stages.depth.triangle_caster`) where the
    scene is planes, boxes and meshes, else ``mj_multiRay``."""
    if backend not in RAYCASTERS:
        raise InputError(f"raycaster: expected one of {', '.join(RAYCASTERS)}, got {backend!r}")
    caster = triangle_caster(model, data, pose) if backend == "embree" else None
    return caster if caster is not None else _MujocoCaster(model, data, pose, cutoff_m)


def _plane_geoms(model) -> list[int]:
    return [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]


def _add_planes(model, data, planes: list[int], pose: CameraPose, rays_cam: np.ndarray, max_depth_m: float,
                geom: np.ndarray, dist: np.ndarray, face: np.ndarray | None = None) -> None:
    """Where a plane of ``planes`` (closed form) is nearer than ``dist``, make it the hit, in place."""
    for g in planes:
        depth = _plane_hits(model, data, g, pose, rays_cam, max_depth_m)
        nearer = depth < dist
        geom[nearer], dist[nearer] = g, depth[nearer]
        if face is not None:
            face[nearer] = _face_key(data.geom_xmat[g].reshape(3, 3)[:, 2][None, :])[0]


def _face_key(normals: np.ndarray) -> np.ndarray:
    """(n, 3) unit normals folded to (n,) numbers (elementwise: no BLAS, see _MujocoCaster.cast)."""
    k = _NORMAL_KEY
    return k[0] * normals[:, 0] + k[1] * normals[:, 1] + k[2] * normals[:, 2]


def _plane_hits(model, data, g: int, pose: CameraPose, rays_cam: np.ndarray, max_depth_m: float) -> np.ndarray:
    """Depth (z) at which (n, 3) unit-z camera rays meet the one-sided plane geom ``g``; inf if not."""
    frame = data.geom_xmat[g].reshape(3, 3)  # columns: the plane's x, y and normal in the world
    local = frame.T @ (pose.position - data.geom_xpos[g])  # the camera centre in the plane's frame
    if local[2] <= 0.0:  # MuJoCo planes are seen from their front side only
        return np.full(rays_cam.shape[0], np.inf)
    to_plane = frame.T @ pose.rotation  # camera-frame ray -> plane-frame direction
    x, y = rays_cam[:, 0].astype(np.float64), rays_cam[:, 1].astype(np.float64)
    along = to_plane[2, 0] * x + to_plane[2, 1] * y + to_plane[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(along < 0, -local[2] / along, np.inf)
    depth[depth > max_depth_m] = np.inf
    for axis in (0, 1):
        if model.geom_size[g][axis] > 0:  # a finite plane: the hit must lie within its half-extent
            reach = local[axis] + depth * (to_plane[axis, 0] * x + to_plane[axis, 1] * y + to_plane[axis, 2])
            with np.errstate(invalid="ignore"):
                depth[~(np.abs(reach) <= model.geom_size[g][axis])] = np.inf
    return depth


def _cull_mask(model, data, geoms: list[int], pose: CameraPose, intr: Intrinsics) -> np.ndarray:
    """Pixels inside the projected world-axis bounding box of any of ``geoms`` (conservative)."""
    mask = np.zeros(intr.shape, dtype=bool)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    for g in geoms:
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g]
        else:
            half = np.full(3, model.geom_rbound[g])
        corners = (data.geom_xpos[g] + signs * half - pose.position) @ pose.rotation  # camera frame
        z = corners[:, 2]
        if np.all(z < _NEAR_M):
            continue  # entirely behind the camera
        if np.any(z < _NEAR_M):
            mask[:] = True  # straddles the camera plane: cast everything
            return mask
        u = intr.fx * corners[:, 0] / z + intr.cx
        v = intr.fy * corners[:, 1] / z + intr.cy
        u0, u1 = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())) + 1, intr.width)
        v0, v1 = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())) + 1, intr.height)
        if u0 < u1 and v0 < v1:
            mask[v0:v1, u0:u1] = True
    return mask


def _coarse_samples(model, data, pose: CameraPose, intr: Intrinsics, s: int, max_depth_m: float, caster):
    """Geom id, depth and face key of every s-th pixel of every s-th row, and the rays cast.

    Planes (the ground) in closed form everywhere; the caster for the samples inside the
    projected bounding boxes of the other geoms, where MuJoCo's answer (planes included)
    replaces the closed form, and a triangle caster's where it is nearer.
    """
    rays = pixel_rays(intr)[::s, ::s].reshape(-1, 3)
    n = rays.shape[0]
    geom = np.full(n, -1, dtype=np.int32)
    dist = np.full(n, np.inf)
    face = np.zeros(n)
    planes = _plane_geoms(model)
    _add_planes(model, data, planes, pose, rays, max_depth_m, geom, dist, face)
    others = [g for g in range(model.ngeom) if g not in planes]
    index = np.flatnonzero(_cull_mask(model, data, others, pose, intr)[::s, ::s])
    cg, cd, cf = caster.cast(rays[index], max_depth_m)
    cast = int(index.size)
    if not caster.includes_planes:
        keep = cd < dist[index]
        index, cg, cd, cf = index[keep], cg[keep], cd[keep], cf[keep]
    geom[index], dist[index], face[index] = cg, cd, cf
    return geom, dist, face, cast


def _cast_exact(caster, model, data, pose: CameraPose, rays_cam: np.ndarray, max_depth_m: float):
    """Geom ids and depths of ``rays_cam`` through the caster, planes included."""
    geom, dist, _ = caster.cast(rays_cam, max_depth_m, faces=False)
    if not caster.includes_planes:
        _add_planes(model, data, _plane_geoms(model), pose, rays_cam, max_depth_m, geom, dist)
    return geom, dist


def raycast(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    pose: CameraPose,
    intrinsics: Intrinsics,
    max_depth_m: float = 20.0,
    step_px: int = 3,
    labels: np.ndarray | None = None,
    backend: str = "embree",
) -> RayCast:
    """Ideal depth and instance mask of the scene seen from ``pose``.

    Args:
        model, data: The scene, with ``mj_forward`` already run (geom poses set).
        pose: Camera pose in the world frame.
        intrinsics: Camera intrinsics (pixels).
        max_depth_m: Hits deeper than this (z, metres) count as nothing hit.
        step_px: Coarse ray spacing s (module docstring); 1 casts every pixel.
        labels: :func:`geom_labels` of ``model``, if already computed.
        backend: ``embree`` (triangles through Open3D's Embree where the scene is planes,
            boxes and meshes, else MuJoCo) or ``mujoco`` (``mj_multiRay`` always).

    Returns:
        Depth (metres, NaN = nothing), mask and the number of rays the caster cast.
    """
    labels = geom_labels(model) if labels is None else labels
    height, width = intrinsics.shape
    rays = pixel_rays(intrinsics)
    # Nothing deeper than max_depth_m along the widest ray (an image corner's) is kept.
    cutoff = max_depth_m * float(np.linalg.norm(rays[[0, 0, -1, -1], [0, -1, 0, -1]], axis=1).max())
    s = int(step_px)
    caster = _caster(model, data, pose, cutoff, backend)
    if s <= 1:
        geom, dist = _cast_exact(caster, model, data, pose, rays.reshape(-1, 3), max_depth_m)
        depth = dist.reshape(height, width).astype(np.float32)
        depth[np.isinf(depth)] = np.nan
        return RayCast(depth, labels[geom].reshape(height, width), geom.size)

    # Coarse samples at rows 0, s, 2s, ... and the same columns, padded with one row and
    # one column of "no sample" so that the last cells always count as non-planar.
    cg, cd, cf, coarse_cast = _coarse_samples(model, data, pose, intrinsics, s, max_depth_m, caster)
    hc, wc = rays[::s, ::s].shape[:2]
    geom = np.full((hc + 1, wc + 1), _NO_SAMPLE, dtype=np.int32)
    geom[:hc, :wc] = cg.reshape(hc, wc)
    # Inverse depth, 0 where nothing is hit (infinitely far), in float32: its relative
    # precision, 6e-8, is a fraction of a micrometre at these depths.
    inv = np.zeros((hc + 1, wc + 1), dtype=np.float32)
    with np.errstate(divide="ignore"):
        inv[:hc, :wc] = (1.0 / cd).reshape(hc, wc)
    face = np.zeros((hc + 1, wc + 1))  # a number per face: (normal . _NORMAL_KEY), 0 for misses
    face[:hc, :wc] = cf.reshape(hc, wc)

    corners = [(slice(0, hc), slice(0, wc)), (slice(1, None), slice(0, wc)),
               (slice(0, hc), slice(1, None)), (slice(1, None), slice(1, None))]
    g00 = geom[corners[0]]
    planar = g00 != _NO_SAMPLE
    for rows, cols in corners[1:]:
        planar &= geom[rows, cols] == g00
        planar &= np.abs(face[rows, cols] - face[corners[0]]) <= _NORMAL_TOL
    w00, w10, w01, w11 = (inv[rows, cols] for rows, cols in corners)
    # Bilinear interpolation as w00 + fa d10 + fb d01 + fa fb d11 (fewest operations).
    d10, d01 = w10 - w00, w01 - w00
    d11 = w11 - w10 - d01

    depth = np.empty((height, width), dtype=np.float32)
    mask = np.empty((height, width), dtype=np.uint8)
    exact = np.zeros((height, width), dtype=bool)
    cell_labels = labels[g00]
    for a in range(s):
        for b in range(s):
            # Pixels (s i + a, s j + b): bilinear weights a / s down and b / s across.
            n_rows, n_cols = len(range(a, height, s)), len(range(b, width, s))
            cells = (slice(0, n_rows), slice(0, n_cols))
            w = w00[cells].copy()
            if a:
                w += np.float32(a / s) * d10[cells]
            if b:
                w += np.float32(b / s) * d01[cells]
            if a and b:
                w += np.float32(a * b / (s * s)) * d11[cells]
            with np.errstate(divide="ignore"):
                np.divide(np.float32(1.0), w, out=depth[a::s, b::s])
            mask[a::s, b::s] = cell_labels[cells]
            if a or b:
                exact[a::s, b::s] = ~planar[cells]
    index = np.flatnonzero(exact)
    fg, fd = _cast_exact(caster, model, data, pose, rays.reshape(-1, 3)[index], max_depth_m)
    depth.reshape(-1)[index] = fd
    mask.reshape(-1)[index] = labels[fg]
    depth[np.isinf(depth)] = np.nan
    return RayCast(depth, mask, coarse_cast + int(index.size))

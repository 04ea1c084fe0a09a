"""A pile seen by a depth camera: world points, singulation and per-candidate estimates (SPEC B).

The steps of :mod:`stages.piles.perception`, as plain functions. Frames: the camera
frame is OpenCV's (:mod:`stages.depth.camera`); everything returned is in the world
frame (z up, m), with heights measured from the *fitted* ground plane, as a robot that
knows its camera pose but not the floor would measure them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree

from pipeline.errors import InputError
from schemas.depth import MASK_FIRST_OBJECT
from stages.depth.camera import Intrinsics, backproject
from stages.depth.kinect import simulate_kinect
from stages.depth.kinect_params import KinectParams
from stages.depth.planes import PlaneRemovalParams, remove_ground_plane
from stages.depth.raycast import raycast
from stages.depth.viewpoint import look_from

KINECT_FOCAL_PX_AT_640 = 580.0


@dataclass(frozen=True)
class Cloud:
    """Measured points above the fitted plane: ``points`` (n, 3) world, m; ``labels`` (n,) the
    object owning each pixel in the clean ray cast (-1: none); the plane ``normal . p + offset
    = 0`` (world, unit normal up); the camera centre (world, m)."""

    points: np.ndarray
    labels: np.ndarray
    normal: np.ndarray
    offset: float
    camera: np.ndarray

    def height(self, p: np.ndarray) -> np.ndarray:
        """Height (m) of points (n, 3) above the fitted plane."""
        return p @ self.normal + self.offset


def world_points(model, data, objects: list[dict], params, rng: np.random.Generator) -> Cloud:
    """Render, measure and back-project one pile (:mod:`stages.piles.perception` steps 1)."""
    scale = params.width_px / 640.0
    intr = Intrinsics(width=params.width_px, height=params.height_px,
                      fx=KINECT_FOCAL_PX_AT_640 * scale, fy=KINECT_FOCAL_PX_AT_640 * scale)
    centre = np.mean([[o["com_x_m"], o["com_y_m"], 0.0] for o in objects], axis=0) + [0.0, 0.0, 0.1]
    pose = look_from(centre, float(rng.uniform(*params.distance_m)), float(rng.uniform(*params.elevation_deg)),
                     float(rng.uniform(*params.azimuth_deg)))
    cast = raycast(model, data, pose, intr)
    noisy = simulate_kinect(cast.depth_m, intr, KinectParams(), rng)
    plane_seed = int(rng.integers(2**31 - 1))
    empty = Cloud(np.zeros((0, 3)), np.zeros(0, int), np.array([0.0, 0.0, 1.0]), 0.0, pose.position)
    try:
        removed = remove_ground_plane(noisy, intr, PlaneRemovalParams(distance_threshold_m=params.plane_threshold_m,
                                                                       seed=plane_seed))
    except InputError:  # the camera sees nothing
        return empty
    valid = np.isfinite(removed.depth_m)
    if removed.plane is None or not valid.any():
        return empty
    cam = backproject(removed.depth_m, intr)[valid].astype(np.float64)
    world = cam @ pose.rotation.T + pose.position
    n_cam, d_cam = np.array(removed.plane[:3]), removed.plane[3]
    normal = pose.rotation @ n_cam  # towards the camera: up
    offset = float(d_cam - normal @ pose.position)
    labels = cast.mask[valid].astype(int) - MASK_FIRST_OBJECT
    labels[labels < 0] = -1
    h = world @ normal + offset
    keep = (h > params.plane_threshold_m) & (h < 3.0)
    return Cloud(world[keep], labels[keep], normal, offset, pose.position)


def _voxels(cloud: Cloud, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Voxel centroids (m) and the label of each voxel's first point, in voxel-key order."""
    keys = np.floor(cloud.points / size).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    counts = np.bincount(inverse).astype(float)
    centroids = np.column_stack([np.bincount(inverse, cloud.points[:, k]) / counts for k in range(3)])
    return centroids, cloud.labels[first]


def singulate(cloud: Cloud, params) -> list[tuple[np.ndarray, np.ndarray]]:
    """Object candidates: (points (m, 3), labels (m,)) per candidate, largest first.

    DBSCAN (Open3D) on a voxel grid separates groups that do not touch; inside a group,
    neighbouring voxels stay connected unless the pair is concave, ``(n_i - n_j) . d_ij <
    -concave_tolerance`` with ``d_ij`` the unit vector from j to i (LCCP's convexity
    criterion): two objects meet at a concave crease, one object's faces at convex edges.
    """
    if len(cloud.points) < params.min_points:
        return []
    pts, labels = _voxels(cloud, params.voxel_m)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3.0 * params.voxel_m, max_nn=24))
    pcd.orient_normals_towards_camera_location(cloud.camera)
    normals = np.asarray(pcd.normals)
    groups = np.asarray(pcd.cluster_dbscan(params.cluster_eps_m, 4))
    pairs = cKDTree(pts).query_pairs(1.8 * params.voxel_m, output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = pts[i] - pts[j]
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        convex = np.einsum("ij,ij->i", normals[i] - normals[j], d) >= -params.concave_tolerance
        keep = convex & (groups[i] == groups[j]) & (groups[i] >= 0)
        i, j = i[keep], j[keep]
    else:
        i = j = np.zeros(0, int)
    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(len(pts), len(pts)))
    _, component = connected_components(graph, directed=False)
    sizes = np.bincount(component)
    order = sorted((c for c in range(len(sizes)) if sizes[c] >= params.min_points),
                   key=lambda c: (-sizes[c], int(np.flatnonzero(component == c)[0])))
    return [(pts[component == c], labels[component == c]) for c in order]


@dataclass(frozen=True)
class Candidate:
    """Estimates of one candidate (world frame, m, kg)."""

    points: np.ndarray
    com: np.ndarray  # centroid of the convex hull: the centre of volume
    points_mean: np.ndarray  # mean of the points, for comparison (SPEC B)
    volume_m3: float
    mass_kg: float
    lowest_m: float  # lowest point above the fitted plane
    match: int  # object owning most points (-1 none)
    purity: float

    def grasp_pose(self) -> np.ndarray:
        """Top grasp as :func:`stages.piles.object_labels.top_grasp`, from the points: origin above
        the centroid at the highest point, z down, x along the points' main horizontal axis."""
        xy = self.points[:, :2] - self.points[:, :2].mean(0)
        _, vecs = np.linalg.eigh(xy.T @ xy)
        x = np.array([*vecs[:, -1], 0.0])
        z = np.array([0.0, 0.0, -1.0])
        pose = np.eye(4)
        pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        pose[:3, 3] = (self.com[0], self.com[1], self.points[:, 2].max())
        return pose


def _hull(points: np.ndarray) -> tuple[float, np.ndarray] | None:
    """Volume (m^3) and centroid of the convex hull (tetrahedra from an inner point); None if flat."""
    try:
        hull = ConvexHull(points)
    except QhullError:
        return None
    inner = points[hull.vertices].mean(0)
    tri = points[hull.simplices]  # (f, 3, 3)
    vol = np.abs(np.einsum("ij,ij->i", tri[:, 0] - inner, np.cross(tri[:, 1] - inner, tri[:, 2] - inner))) / 6.0
    if vol.sum() <= 1e-9:
        return None
    centroids = (tri.sum(1) + inner) / 4.0
    return float(vol.sum()), (vol[:, None] * centroids).sum(0) / vol.sum()


def estimate_all(groups: list[tuple[np.ndarray, np.ndarray]], cloud: Cloud, params) -> list[Candidate]:
    """Hull estimates of every candidate; points drop to the highest other candidate below
    them (within a 2-voxel cell) or to the fitted ground plane. Flat candidates are dropped."""
    cell = 2.0 * params.voxel_m
    out = []
    for k, (pts, labels) in enumerate(groups):
        h = cloud.height(pts)
        others = [p for j, (p, _) in enumerate(groups) if j != k]
        floor = np.zeros(len(pts))
        if others:
            other = np.vstack(others)
            table: dict[tuple[int, int], float] = {}
            for key, z in zip(map(tuple, np.floor(other[:, :2] / cell).astype(int)), cloud.height(other)):
                table[key] = max(table.get(key, -math.inf), float(z))
            below = np.array([table.get(key, -math.inf) for key in map(tuple, np.floor(pts[:, :2] / cell).astype(int))])
            floor = np.where((below > 0.0) & (below < h - params.voxel_m), below, 0.0)
        dropped = pts - (h - floor)[:, None] * cloud.normal
        hull = _hull(np.vstack([pts, dropped]))
        if hull is None:
            continue
        volume, com = hull
        owners = labels[labels >= 0]
        match = int(np.bincount(owners).argmax()) if owners.size else -1
        purity = float(np.mean(labels == match)) if match >= 0 else 0.0
        out.append(Candidate(pts, com, pts.mean(0), volume, volume * params.density_kg_m3, float(h.min()),
                             match, purity))
    return out

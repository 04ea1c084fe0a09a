"""Outcome features and the instructor's success rule of the placement tasks (SPEC A1).

Pure array functions over the episode and object tables, vectorised over all placements.
Frames and units as in :mod:`schemas.placement` and :mod:`schemas.features`.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas.features import FEATURES_V1

_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def placement_keys(episode: np.ndarray, obj: np.ndarray | int) -> pa.Array:
    """The placement key ``e<episode>/o<object>`` of every row, built in Arrow: no Python
    string per placement (a 100,000-episode dataset has 300,000 of them)."""
    objects = np.broadcast_to(np.asarray(obj, dtype=np.int64), np.shape(episode))
    return pc.binary_join_element_wise(
        pc.binary_join_element_wise("e", pc.cast(pa.array(episode, pa.int64()), pa.string()), ""),
        pc.binary_join_element_wise("o", pc.cast(pa.array(objects), pa.string()), ""), "/")


def quaternion_matrices(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4) ``[w, x, y, z]``."""
    q = q_wxyz / np.linalg.norm(q_wxyz, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def box_vertices(centres: np.ndarray, rotations: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """World-frame corners (N, 8, 3) of boxes with centres (N, 3), rotations (N, 3, 3), full sizes (N, 3)."""
    local = _CORNERS[None, :, :] * (sizes[:, None, :] / 2)
    return centres[:, None, :] + np.einsum("nij,nkj->nki", rotations, local)


def to_container_frame(points: np.ndarray, origin: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World points (N, K, 3) in the container frame of each row (origin (N, 3), yaw (N,))."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    d = points - origin[:, None, :]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], axis=-1)


def _column(table: pa.Table, name: str) -> np.ndarray:
    return table.column(name).to_numpy()


def placement_features(episodes: pa.Table, objects: pa.Table, bounds_tolerance_m: float) -> pa.Table:
    """One feature row per object of every episode with status ``ok`` (see ``FEATURES_V1``).

    Args:
        bounds_tolerance_m: slack of the success test. MuJoCo contacts are soft (about a
            millimetre of penetration at rest), so a cuboid lying on the inner floor has
            vertices a hair below it.
    """
    ok = episodes.filter(pc.equal(episodes.column("status"), "ok"))
    joined = objects.join(ok, keys="episode", join_type="inner").sort_by([("episode", "ascending"), ("object", "ascending")])
    if joined.num_rows == 0:
        return FEATURES_V1.arrow().empty_table()
    col = lambda name: _column(joined, name)  # noqa: E731 - local shorthand
    centres = np.stack([col("final_x_m"), col("final_y_m"), col("final_z_m")], 1)
    quats = np.stack([col("final_qw"), col("final_qx"), col("final_qy"), col("final_qz")], 1)
    sizes = np.stack([col("size_x_m"), col("size_y_m"), col("size_z_m")], 1)
    rotations = quaternion_matrices(quats)
    vertices = box_vertices(centres, rotations, sizes)
    origin = np.stack([col("container_x_m"), col("container_y_m"), col("container_floor_z_m")], 1)
    yaw = col("container_yaw_rad")
    hx, hy, height = col("container_inner_x_m") / 2, col("container_inner_y_m") / 2, col("container_height_m")
    local_vertices = to_container_frame(vertices, origin, yaw)
    local_centre = to_container_frame(centres[:, None, :], origin, yaw)[:, 0, :]
    tol = bounds_tolerance_m
    inside_xy = (np.abs(local_vertices[..., 0]) <= hx[:, None] + tol) & (np.abs(local_vertices[..., 1]) <= hy[:, None] + tol)
    inside_z = (local_vertices[..., 2] >= -tol) & (local_vertices[..., 2] <= height[:, None] + tol)
    rel_x, rel_y = local_centre[:, 0] / hx, local_centre[:, 1] / hy
    # |R[2, i]| is how well object axis i points up; the best one gives the tilt, which is
    # invariant to the cuboid's symmetries (flipping or swapping axes).
    up_alignment = np.abs(rotations[:, 2, :]).max(axis=1)
    rim_z = origin[:, 2] + height
    return pa.table({
        "episode": col("episode"),
        "object": col("object"),
        "placement": placement_keys(col("episode"), col("object")),
        "success": (inside_xy & inside_z).all(axis=1),
        "rel_x": rel_x,
        "rel_y": rel_y,
        "rel_z": local_centre[:, 2] / height,
        "rel_xy_max": np.maximum(np.abs(rel_x), np.abs(rel_y)),
        "tilt_deg": np.degrees(np.arccos(np.clip(up_alignment, -1.0, 1.0))),
        "container_contacts": col("container_contacts"),
        "object_contacts": col("object_contacts"),
        "ground_contact": col("ground_contact").astype(np.int64),
        "max_vertex_z_above_rim_m": vertices[..., 2].max(axis=1) - rim_z,
        "min_vertex_z_m": vertices[..., 2].min(axis=1),
        "vertices_inside_xy": inside_xy.mean(axis=1),
    })

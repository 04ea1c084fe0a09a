"""Outcome features and the success rule of the task ``stacking`` (SPEC A3).

Pure array functions over the episode and object tables of :mod:`schemas.stacking`
(frames and units there), vectorised over all episodes: one row per ``ok`` episode, for
its placed box.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas.stacking import DISPLACED_M, STACK_FEATURES_V1
from stages.tasks.placement_features import placement_keys, quaternion_matrices


def hull_area(points: np.ndarray) -> float:
    """Area (m^2) of the convex hull of XY points (K, 2); 0 for fewer than three or collinear points."""
    # SciPy here, not at the top: every stage process and dask worker imports the tasks,
    # and scipy.spatial takes about half a second to import
    from scipy.spatial import ConvexHull, QhullError

    if len(points) < 3:
        return 0.0
    try:
        return float(ConvexHull(points).volume)  # in 2-D, qhull's "volume" is the area
    except QhullError:  # collinear or coincident points: no area
        return 0.0


def stacking_features(episodes: pa.Table, objects: pa.Table, bounds_tolerance_m: float) -> pa.Table:
    """One feature row per episode with status ``ok``, for its placed box (``STACK_FEATURES_V1``).

    Args:
        bounds_tolerance_m: slack of the "centre over the top face" test (m).
    """
    ok = episodes.filter(pc.equal(episodes.column("status"), "ok")).select(["episode", "n_stack", "stack_height_m"])
    joined = objects.join(ok, keys="episode", join_type="inner")
    joined = joined.sort_by([("episode", "ascending"), ("object", "ascending")])
    if joined.num_rows == 0:
        return STACK_FEATURES_V1.arrow().empty_table()
    col = lambda name: joined.column(name).to_numpy(zero_copy_only=False)  # noqa: E731 - local shorthand
    episode = col("episode")
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    counts = np.diff(np.r_[starts, len(episode)])
    placed, top = starts + counts - 1, starts + counts - 2
    is_stack = col("role") == "stack"

    half = np.stack([col(f"box_half_{k}_m") for k in "xyz"], 1)
    r_box = quaternion_matrices(np.stack([col(f"final_q{k}") for k in "wxyz"], 1)) @ quaternion_matrices(
        np.stack([col(f"box_q{k}") for k in "wxyz"], 1))
    final = np.stack([col(f"final_com_{k}_m") for k in "xyz"], 1)
    initial = np.stack([col(f"initial_com_{k}_m") for k in "xyz"], 1)
    final_half_height = np.einsum("nj,nj->n", np.abs(r_box[:, 2, :]), half)
    stack_top = col("stack_height_m")
    nominal_z = np.where(is_stack, initial[:, 2], stack_top + final_half_height)
    displaced = is_stack & (np.linalg.norm(final - initial, axis=1) > DISPLACED_M)
    ground = col("ground_contact").astype(np.int64)
    touching = col("object_contacts").astype(float)

    over_face = _over_top_face(final[placed], final[top], r_box[top], half[top], col("rest_axis")[top],
                               bounds_tolerance_m)
    n_displaced = np.add.reduceat(displaced.astype(np.int64), starts)
    success = (col("support_contact")[placed] & ~col("ground_contact")[placed] & (col("object_contacts")[placed] == 1)
               & over_face & (n_displaced == 0))
    up_alignment = np.abs(r_box[placed, 2, :]).max(axis=1)
    drop = np.where(is_stack, initial[:, 2] - final[:, 2], -np.inf)
    heights = [final[s : s + c - 1, 2] for s, c in zip(starts, counts)]
    return pa.table({
        "episode": episode[placed],
        "object": col("object")[placed],
        "placement": placement_keys(episode[placed], col("object")[placed]),
        "success": success,
        "hull_area_m2": [hull_area(final[s : s + c, :2]) for s, c in zip(starts, counts)],
        "contacts_per_object": np.add.reduceat(touching, starts) / 2 / counts,
        "height_change_sum_m": np.add.reduceat(final[:, 2] - nominal_z, starts),
        "ground_contacts": np.add.reduceat(ground, starts),
        "placed_above_top_m": final[placed, 2] - final_half_height[placed] - stack_top[placed],
        "placed_distance_xy_m": np.linalg.norm(final[placed, :2] - initial[top, :2], axis=1),
        "placed_ground_contact": ground[placed],
        "placed_tilt_deg": np.degrees(np.arccos(np.clip(up_alignment, -1.0, 1.0))),
        "stack_displaced": n_displaced,
        "stack_intact": (n_displaced == 0).astype(np.int64),
        "stack_max_drop_m": np.maximum.reduceat(drop, starts),
        "stack_monotonic": np.array([int(np.all(np.diff(h) > 0)) for h in heights], dtype=np.int64),
        "n_stack": col("n_stack")[placed],
    })


def _over_top_face(centre: np.ndarray, top_centre: np.ndarray, top_rotation: np.ndarray, top_half: np.ndarray,
                   rest_axis: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Whether each placed box centre lies over its top member's top face (within ``tolerance_m``).

    The top face is the one the member stood on upside down: its in-plane axes are box
    axes ``rest_axis + 1`` and ``+ 2`` (mod 3); the test is in the member's final box frame.
    """
    local = np.abs(np.einsum("nji,nj->ni", top_rotation, centre - top_centre))
    rows = np.arange(len(centre))
    inside = np.ones(len(centre), dtype=bool)
    for step in (1, 2):
        axis = (rest_axis + step) % 3
        inside &= local[rows, axis] <= top_half[rows, axis] + tolerance_m
    return inside

"""Outcome features and the success rule of the task ``clutter_placement`` (SPEC A2).

Pure array functions over the episode and object tables of :mod:`schemas.clutter`
(frames and units there): one row per ``ok`` episode, for its manipuland (object 0).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas.clutter import CLUTTER_FEATURES_V1
from stages.tasks.placement_features import placement_keys, quaternion_matrices, to_container_frame


def _column(table: pa.Table, name: str) -> np.ndarray:
    return table.column(name).to_numpy(zero_copy_only=False)


SUPPORT_PRIORITY = (("support_clutter", "clutter"), ("support_rim", "rim"), ("support_floor", "floor"),
                    ("support_ground", "ground"))


def clutter_features(episodes: pa.Table, objects: pa.Table, bounds_tolerance_m: float) -> pa.Table:
    """One feature row per episode with status ``ok``: the manipuland's (object 0, ``CLUTTER_FEATURES_V1``).

    Success (SPEC A2): the manipuland's centroid (the asset's ``centroid_m`` carried by its
    final pose) lies within the bin's inner bounds, ``bounds_tolerance_m`` of slack on
    every side.
    """
    ok = episodes.filter(pc.equal(episodes.column("status"), "ok"))
    manipulands = objects.filter(pc.equal(objects.column("object"), 0))
    joined = manipulands.join(ok, keys="episode", join_type="inner").sort_by("episode")
    if joined.num_rows == 0:
        return CLUTTER_FEATURES_V1.arrow().empty_table()
    col = lambda name: _column(joined, name)  # noqa: E731 - local shorthand
    origin_body = np.stack([col("final_x_m"), col("final_y_m"), col("final_z_m")], 1)
    rotations = quaternion_matrices(np.stack([col("final_qw"), col("final_qx"), col("final_qy"), col("final_qz")], 1))
    centroid_body = np.stack([col("centroid_x_m"), col("centroid_y_m"), col("centroid_z_m")], 1)
    centroid = origin_body + np.einsum("nij,nj->ni", rotations, centroid_body)
    origin = np.stack([col("container_x_m"), col("container_y_m"), col("container_floor_z_m")], 1)
    local = to_container_frame(centroid[:, None, :], origin, col("container_yaw_rad"))[:, 0, :]
    hx, hy, height = col("container_inner_x_m") / 2, col("container_inner_y_m") / 2, col("container_height_m")
    tol = bounds_tolerance_m
    success = ((np.abs(local[:, 0]) <= hx + tol) & (np.abs(local[:, 1]) <= hy + tol)
               & (local[:, 2] >= -tol) & (local[:, 2] <= height + tol))
    rel_x, rel_y = local[:, 0] / hx, local[:, 1] / hy
    supports = {
        "support_floor": col("supported_by_floor"), "support_rim": col("supported_by_wall"),
        "support_clutter": col("supported_by_object"), "support_ground": col("supported_by_ground"),
    }
    # The bottle's z axis is its up; folding by |.| makes upright and upside down both "on end".
    tilt = np.degrees(np.arccos(np.clip(np.abs(rotations[:, 2, 2]), 0.0, 1.0)))
    return pa.table({
        "episode": col("episode"),
        "object": col("object"),
        "placement": placement_keys(col("episode"), 0),
        "success": success,
        "rel_x": rel_x,
        "rel_y": rel_y,
        "rel_z": local[:, 2] / height,
        "rel_xy_max": np.maximum(np.abs(rel_x), np.abs(rel_y)),
        "tilt_deg": tilt,
        "container_contacts": col("container_contacts"),
        "object_contacts": col("object_contacts"),
        "ground_contact": col("ground_contact").astype(np.int64),
        "centroid_above_rim_m": local[:, 2] - height,
        **{name: value.astype(np.int64) for name, value in supports.items()},
        "support": _main_support(supports),
    })


def _main_support(supports: dict[str, np.ndarray]) -> list[str]:
    """The first support of :data:`SUPPORT_PRIORITY` each row has, else ``none``."""
    labels = np.full(len(next(iter(supports.values()))), "none", dtype=object)
    for name, label in reversed(SUPPORT_PRIORITY):
        labels[supports[name].astype(bool)] = label
    return labels.tolist()

"""Outcome features: one row per judged object placement (SPEC A1).

Positions are in the container frame (origin at the centre of the inner floor surface,
z up) and normalised by the container's inner half-extents, so 1.0 is the inner wall
and the rim, whatever the container's scale.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

_I64, _F64, _BOOL = pa.int64(), pa.float64(), pa.bool_()

# The columns DBSCAN clusters on, in this order (all numeric, finite). The signed rel_x and
# rel_y are left out: the container is symmetric, so "outside to the left" and "outside to
# the right" are one failure mode, which rel_xy_max describes.
CLUSTER_FEATURES = (
    "rel_z",
    "rel_xy_max",
    "tilt_deg",
    "container_contacts",
    "object_contacts",
    "ground_contact",
    "max_vertex_z_above_rim_m",
    "vertices_inside_xy",
)

FEATURES_V1 = TableSchema(
    name="placement.features",
    version=1,
    doc="Outcome features of every object of every episode that ended with status 'ok'.",
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("object", _I64, "", "object index within the episode"),
        Column("placement", pa.string(), "", "stable placement id 'e<episode>/o<object>'"),
        Column("success", _BOOL, "", "every vertex within the container's inner R^3 bounds (SPEC A1)"),
        Column("rel_x", _F64, "", "centre x in the container frame / inner half-length"),
        Column("rel_y", _F64, "", "centre y in the container frame / inner half-width"),
        Column("rel_z", _F64, "", "centre height above the inner floor / inner height (1 = rim)"),
        Column("rel_xy_max", _F64, "", "max(|rel_x|, |rel_y|): > 1 means the centre is outside in XY"),
        Column("tilt_deg", _F64, "deg", "angle between world up and the nearest object axis (0 = a face down)"),
        Column("container_contacts", _I64, "", "container parts touched at rest (floor and walls)"),
        Column("object_contacts", _I64, "", "other objects touched at rest"),
        Column("ground_contact", _I64, "", "1 if the object touches the ground plane at rest"),
        Column("max_vertex_z_above_rim_m", _F64, "m", "highest vertex z minus the rim's z (> 0: sticks out)"),
        Column("min_vertex_z_m", _F64, "m", "lowest vertex z in the world frame"),
        Column("vertices_inside_xy", _F64, "", "share of the 8 vertices inside the container's inner XY bounds"),
    ),
)

# Words for a mode's readable key: column -> (word when the mode's mean is low, when high),
# in priority order. A mode key is built from the first features, in this order, whose
# standardised difference from the other failures exceeds a threshold (stages.modes.keys).
FEATURE_WORDS = {
    "rel_xy_max": ("inside", "outside"),
    "max_vertex_z_above_rim_m": ("below-rim", "above-rim"),
    "ground_contact": ("off-ground", "on-ground"),
    "container_contacts": ("off-container", "on-container"),
    "tilt_deg": ("flat", "tilted"),
    "object_contacts": ("alone", "on-objects"),
    "rel_z": ("low", "raised"),
    "vertices_inside_xy": ("beyond-walls", "within-walls"),
}

"""Episode, object and feature tables of the placement-within-clutter task (SPEC A2).

Frames: the world frame has z up with the ground plane at z = 0. The container frame has
its origin at the centre of the container's inner floor surface, x and y along the
container's inner length and width, z up (as :mod:`schemas.placement`). An object's body
frame is its YCB mesh frame (``assets/ycb/SOURCES.md`` section 2.4: z up when the object
stands in its usual pose, origin near the bottom, not centred). Lengths are metres,
angles radians unless the column name says otherwise.

The container columns of the episodes table are those of ``placement.episodes``, by
name, type and meaning, because the render and report stages read them for any task.
The trajectory MCAP is ``placement.trajectory``: each object is drawn as its oriented
bounding box (``meta.json`` ``box_primitive``) locked to its body frame.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.placement import EPISODES_V1, TRAJECTORY_V1
from schemas.table import SIMULATED_EPISODE_COLUMNS, Column, McapProfile, TableSchema

_I64, _F64, _STR, _BOOL = pa.int64(), pa.float64(), pa.string(), pa.bool_()

# The container columns, taken from placement.episodes rather than restated, so the two
# cannot drift apart.
_CONTAINER_COLUMNS = EPISODES_V1.columns[len(SIMULATED_EPISODE_COLUMNS):]

ROLES = ("manipuland", "clutter")

CLUTTER_EPISODES_V1 = TableSchema(
    name="clutter.episodes",
    version=1,
    doc="One row per simulated episode: its seed, every sampled parameter and how it ended.",
    columns=(
        *SIMULATED_EPISODE_COLUMNS,
        *_CONTAINER_COLUMNS,
        Column("assets_dir", _STR, "", "the assets_dir setting the objects were read from, as written in params.yaml"),
        Column("n_clutter", _I64, "", "clutter objects placed before the manipuland (n_objects - 1)"),
        Column("clutter_status", _STR, "", "how the clutter settle ended: ok (at rest) or timeout (manipuland released anyway)"),
        Column("clutter_settle_time_s", _F64, "s", "simulated time of the clutter settle, before the manipuland's release"),
        Column("clutter_top_z_m", _F64, "m",
               "highest world z of the settled clutter (0 without clutter; NaN when its settle diverged or left the world)"),
    ),
)

CLUTTER_OBJECTS_V2 = TableSchema(
    name="clutter.objects",
    version=2,
    doc=(
        "One row per object: the manipuland is object 0 (body 'o0'), clutter objects 1..n. Sampled release pose,"
        " pose just before the manipuland's release, final pose, speed, contacts and supports at rest."
    ),
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("object", _I64, "", "object index within the episode; 0 is the manipuland"),
        Column("asset", _STR, "", "YCB object folder, e.g. 006_mustard_bottle"),
        Column("role", _STR, "", "manipuland | clutter"),
        Column("collision", _STR, "", "hulls (the asset's convex collision parts) | box (its oriented bounding box)"),
        Column("mass_kg", _F64, "kg", "YCB mass"),
        Column("centroid_x_m", _F64, "m", "the asset's centroid (meta.json centroid_m), x in the body frame"),
        Column("centroid_y_m", _F64, "m", "centroid y in the body frame"),
        Column("centroid_z_m", _F64, "m", "centroid z in the body frame"),
        Column("drop_offset_x_m", _F64, "m", "sampled release offset of the centroid from the container centre, world x"),
        Column("drop_offset_y_m", _F64, "m", "sampled release offset of the centroid, world y"),
        Column("drop_z_m", _F64, "m", "release height of the centroid, world z, after overlap rectification"),
        Column("drop_roll_rad", _F64, "rad", "sampled release roll (x-y-z Euler, extrinsic, of the body frame)"),
        Column("drop_pitch_rad", _F64, "rad", "sampled release pitch"),
        Column("drop_yaw_rad", _F64, "rad", "sampled release yaw"),
        Column("rectified_lift_m", _F64, "m", "height added to remove overlaps at release (0 if none)"),
        *(Column(f"before_{k}", _F64, unit, f"body-frame origin {what} when the manipuland is released (the settled "
                 "clutter a camera sees before the placement); NaN for the manipuland and where the clutter never settled")
          for k, unit, what in (("x_m", "m", "x, world frame"), ("y_m", "m", "y"), ("z_m", "m", "z"),
                                ("qw", "", "orientation quaternion w"), ("qx", "", "quaternion x"),
                                ("qy", "", "quaternion y"), ("qz", "", "quaternion z"))),
        Column("final_x_m", _F64, "m", "final body-frame origin x, world frame"),
        Column("final_y_m", _F64, "m", "final body-frame origin y, world frame"),
        Column("final_z_m", _F64, "m", "final body-frame origin z, world frame"),
        Column("final_qw", _F64, "", "final orientation quaternion w (body frame in the world frame)"),
        Column("final_qx", _F64, "", "final orientation quaternion x"),
        Column("final_qy", _F64, "", "final orientation quaternion y"),
        Column("final_qz", _F64, "", "final orientation quaternion z"),
        Column("final_speed_m_s", _F64, "m/s", "final linear speed of the body origin"),
        Column("final_angular_speed_rad_s", _F64, "rad/s", "final angular speed"),
        Column("container_contacts", _I64, "", "number of container parts (floor, 4 walls) touched at rest"),
        Column("object_contacts", _I64, "", "number of other objects touched at rest"),
        Column("ground_contact", _BOOL, "", "touches the ground plane at rest"),
        Column("supported_by_floor", _BOOL, "", "a contact with the container floor pushes it up (normal within 60 deg of up)"),
        Column("supported_by_wall", _BOOL, "", "a contact with a container wall pushes it up: it rests on the rim"),
        Column("supported_by_object", _BOOL, "", "a contact with another object pushes it up"),
        Column("supported_by_ground", _BOOL, "", "a contact with the ground plane pushes it up"),
    ),
)

# The columns DBSCAN clusters on, in this order (numeric, finite). As in the cuboid task,
# the signed rel_x and rel_y are left out: the bin is symmetric, so outside on either side
# is one failure mode, described by rel_xy_max.
CLUTTER_CLUSTER_FEATURES = (
    "rel_xy_max",
    "centroid_above_rim_m",
    "rel_z",
    "tilt_deg",
    "container_contacts",
    "object_contacts",
    "ground_contact",
    "support_floor",
    "support_rim",
    "support_clutter",
    "support_ground",
)

CLUTTER_FEATURES_V1 = TableSchema(
    name="clutter.features",
    version=1,
    doc="Outcome features of the manipuland (object 0) of every episode that ended with status 'ok'.",
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("object", _I64, "", "object index within the episode (always 0, the manipuland)"),
        Column("placement", _STR, "", "stable placement id 'e<episode>/o0'"),
        Column("success", _BOOL, "", "the manipuland's centroid within the container's inner R^3 bounds (SPEC A2)"),
        Column("rel_x", _F64, "", "centroid x in the container frame / inner half-length"),
        Column("rel_y", _F64, "", "centroid y in the container frame / inner half-width"),
        Column("rel_z", _F64, "", "centroid height above the inner floor / inner height (1 = rim)"),
        Column("rel_xy_max", _F64, "", "max(|rel_x|, |rel_y|): > 1 means the centroid is outside in XY"),
        Column("tilt_deg", _F64, "deg",
               "angle between the body z axis (the object's up) and world up, folded to [0, 90]: 0 on end, 90 lying"),
        Column("container_contacts", _I64, "", "container parts touched at rest (floor and walls)"),
        Column("object_contacts", _I64, "", "clutter objects touched at rest"),
        Column("ground_contact", _I64, "", "1 if it touches the ground plane at rest"),
        Column("centroid_above_rim_m", _F64, "m", "centroid z minus the rim's z (> 0: held above the rim)"),
        Column("support_floor", _I64, "", "1 if the container floor holds it up"),
        Column("support_rim", _I64, "", "1 if a container wall (its rim) holds it up"),
        Column("support_clutter", _I64, "", "1 if a clutter object holds it up"),
        Column("support_ground", _I64, "", "1 if the ground plane holds it up"),
        Column("support", _STR, "", "main support, by priority: clutter | rim | floor | ground | none"),
    ),
)

# Words for a mode's readable key (stages.modes.keys): column -> (word when the mode's mean
# is low, when high), in priority order. The thesis's two modes come out as
# 'outside-below-rim' (or 'outside-on-ground') and 'inside-above-rim'.
CLUTTER_FEATURE_WORDS = {
    "rel_xy_max": ("inside", "outside"),
    "centroid_above_rim_m": ("below-rim", "above-rim"),
    "support_clutter": ("off-clutter", "on-clutter"),
    "support_rim": ("off-rim", "on-rim"),
    "ground_contact": ("off-ground", "on-ground"),
    "support_floor": ("off-floor", "on-floor"),
    "tilt_deg": ("on-end", "lying"),
    "object_contacts": ("alone", "touching-clutter"),
    "container_contacts": ("off-container", "on-container"),
    "rel_z": ("low", "raised"),
}

CLUTTER_TRAJECTORY: McapProfile = TRAJECTORY_V1
"""The trajectory layout: ``placement.trajectory`` (objects drawn as their oriented bounding boxes)."""

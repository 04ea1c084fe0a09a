"""Episode, object, trajectory and feature tables of the task ``stacking`` (SPEC A3).

Frames: the world frame has z up with the ground plane at z = 0. Each object is a YCB box
simulated as its oriented bounding box (``assets/ycb/SOURCES.md`` section 3), one MuJoCo
box geom of the YCB mass. Two frames belong to an object:

- the *body frame* is the asset's mesh frame (the YCB google_16k frame, origin near the
  bottom, not centred); the ``initial_*`` and ``final_*`` poses are poses of this frame,
  so a textured mesh drawn at them lands where the box was;
- the *box frame* has its origin at the box centre (the centre of mass: the density is
  uniform) and its axes along the box edges; ``box_pos_*``/``box_q*`` place it in the body
  frame and ``box_half_*`` are its half extents along its own x, y, z. The ``*_com_*``
  columns are the box centre in the world.

Stacks are built bottom-up: object ``o0`` lies on the ground, ``o<k>`` on ``o<k-1>``, and
the placed box is the last object ``o<n_stack>``. In its nominal pose an object stands on
one face: box axis ``rest_axis`` points up, box axis ``rest_axis + 1`` (mod 3) points
along the object's yaw direction and ``rest_axis + 2`` (mod 3) 90 degrees to its left.

There is no container. The ``container_*`` columns, which the render and report stages
aim the camera and crop at, describe a *virtual workspace box*: centred on the stack
base's centre with the base's yaw, ``workspace_m`` wide in x and y (so boxes that fell
beside the stack stay in the crop), as tall as the settled stack plus the placed box's
height at release, with floor z 0, wall thickness 0 and scale 1. No geom is built for it.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.placement import EPISODE_STATUSES
from schemas.table import SIMULATED_EPISODE_COLUMNS, Column, McapProfile, TableSchema

_I64, _F64, _STR, _BOOL = pa.int64(), pa.float64(), pa.string(), pa.bool_()

STACK_OVERLAP = "stack_overlap"
STACK_COLLAPSED = "stack_collapsed"
STACKING_STATUSES = (*EPISODE_STATUSES, STACK_OVERLAP, STACK_COLLAPSED)
"""``ok``, the settle outcomes of :mod:`stages.tasks.physics`, and two stacking outcomes:
``stack_overlap`` (the sampled stack's boxes interpenetrate once built: no settle, no
release) and ``stack_collapsed`` (a stack member moved more than ``stack_collapse_m``
while the stack settled, or the stack was still moving after ``stack_settle_s``: the
placed box is never released). Only
``ok`` episodes are judged."""

ROLES = ("stack", "placed")

# Features: a stack member counts as displaced when its centre moved more than this (m).
DISPLACED_M = 0.02

_POSE = ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")
_POSE_DOCS = ("origin x, world frame", "origin y", "origin z", "orientation quaternion w (world frame)",
              "quaternion x", "quaternion y", "quaternion z")


def _pose_columns(prefix: str, when: str) -> tuple[Column, ...]:
    return tuple(
        Column(f"{prefix}_{k}", _F64, "m" if k.endswith("_m") else "", f"body (mesh frame) {doc}, {when}")
        for k, doc in zip(_POSE, _POSE_DOCS)
    )


def _com_columns(prefix: str, when: str) -> tuple[Column, ...]:
    return tuple(Column(f"{prefix}_com_{a}_m", _F64, "m", f"box centre {a}, world frame, {when}") for a in "xyz")


STACK_EPISODES_V1 = TableSchema(
    name="stacking.episodes",
    version=1,
    doc=(
        "One row per simulated stacking episode: its seed, the sampled stack and release, the virtual "
        "workspace box (container_* columns, no geoms) and how it ended. Statuses: "
        + " | ".join(STACKING_STATUSES) + " (see schemas.stacking.STACKING_STATUSES)."
    ),
    columns=(
        *SIMULATED_EPISODE_COLUMNS,
        Column("container_x_m", _F64, "m", "virtual workspace centre x = the stack base's centre, world frame"),
        Column("container_y_m", _F64, "m", "virtual workspace centre y = the stack base's centre"),
        Column("container_yaw_rad", _F64, "rad", "virtual workspace yaw = the stack base's yaw about world z"),
        Column("container_scale_x", _F64, "", "always 1 (no container to scale)"),
        Column("container_scale_y", _F64, "", "always 1"),
        Column("container_scale_z", _F64, "", "always 1"),
        Column("container_inner_x_m", _F64, "m", "virtual workspace length (tasks.stacking.workspace_m)"),
        Column("container_inner_y_m", _F64, "m", "virtual workspace width (tasks.stacking.workspace_m)"),
        Column("container_height_m", _F64, "m", "settled stack height plus the placed box's height at release"),
        Column("container_floor_z_m", _F64, "m", "always 0: the workspace stands on the ground"),
        Column("wall_thickness_m", _F64, "m", "always 0: the workspace has no walls"),
        Column("n_stack", _I64, "", "stack members (n_objects = n_stack + 1 with the placed box)"),
        Column("base_x_m", _F64, "m", "sampled centre x of the stack's bottom box, world frame"),
        Column("base_y_m", _F64, "m", "sampled centre y of the stack's bottom box"),
        Column("base_yaw_rad", _F64, "rad", "sampled yaw of the stack's bottom box about world z"),
        Column("stack_settle_s", _F64, "s", "simulated time the stack took to settle before the release"),
        Column("stack_height_m", _F64, "m", "highest point of the settled stack, world z (NaN if never settled)"),
        Column("release_offset_u_m", _F64, "m",
               "sampled release offset of the placed box's centre from the top member's settled centre, "
               "along the top member's yaw direction"),
        Column("release_offset_v_m", _F64, "m", "sampled release offset, 90 degrees left of the top member's yaw"),
        Column("release_yaw_rad", _F64, "rad", "sampled yaw of the placed box relative to the top member"),
        Column("release_roll_rad", _F64, "rad", "sampled tilt about world x at release (applied after the yaw)"),
        Column("release_pitch_rad", _F64, "rad", "sampled tilt about world y at release (applied after the roll)"),
        Column("release_clearance_m", _F64, "m", "sampled gap between the placed box's lowest corner and the stack top"),
        Column("release_vx_m_s", _F64, "m/s", "placed box velocity at release, world x"),
        Column("release_vy_m_s", _F64, "m/s", "placed box velocity at release, world y"),
        Column("release_vz_m_s", _F64, "m/s", "placed box velocity at release, world z (negative: downwards)"),
    ),
)

STACK_OBJECTS_V1 = TableSchema(
    name="stacking.objects",
    version=1,
    doc=(
        "One row per box: the stack members bottom-up (object 0 .. n_stack - 1), then the placed box "
        "(object n_stack). Poses are of the body (mesh) frame, centres of the box; see schemas.stacking."
    ),
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("object", _I64, "", "object index within the episode: the body o<object>"),
        Column("asset", _STR, "", "YCB object folder, e.g. 003_cracker_box"),
        Column("role", _STR, "", "stack | placed"),
        Column("level", _I64, "", "0 = on the ground, k = on object k - 1; the placed box's level is n_stack"),
        Column("rest_axis", _I64, "", "box axis (0, 1, 2) pointing up in the nominal pose (before any tilt)"),
        Column("mass_kg", _F64, "kg", "YCB mass"),
        Column("box_half_x_m", _F64, "m", "box half extent along the box frame's x"),
        Column("box_half_y_m", _F64, "m", "box half extent along y"),
        Column("box_half_z_m", _F64, "m", "box half extent along z"),
        Column("box_pos_x_m", _F64, "m", "box centre x in the body (mesh) frame"),
        Column("box_pos_y_m", _F64, "m", "box centre y in the body frame"),
        Column("box_pos_z_m", _F64, "m", "box centre z in the body frame"),
        Column("box_qw", _F64, "", "box frame orientation in the body frame, quaternion w"),
        Column("box_qx", _F64, "", "quaternion x"),
        Column("box_qy", _F64, "", "quaternion y"),
        Column("box_qz", _F64, "", "quaternion z"),
        Column("offset_u_m", _F64, "m", "stack members above the base: sampled centre offset from the supporting "
               "member's centre along its yaw direction (0 for the base and the placed box)"),
        Column("offset_v_m", _F64, "m", "sampled centre offset 90 degrees left of the support's yaw (0 likewise)"),
        Column("yaw_rad", _F64, "rad", "nominal yaw about world z (base: sampled; members: support's + sampled step)"),
        *_pose_columns("initial", "after the stack settled (placed box: at release)"),
        *_com_columns("initial", "after the stack settled (placed box: at release)"),
        *_pose_columns("final", "at rest (NaN where the episode diverged or the box was never released)"),
        *_com_columns("final", "at rest"),
        Column("final_speed_m_s", _F64, "m/s", "final linear speed of the body origin"),
        Column("final_angular_speed_rad_s", _F64, "rad/s", "final angular speed"),
        Column("ground_contact", _BOOL, "", "touches the ground plane at rest"),
        Column("object_contacts", _I64, "", "number of other boxes touched at rest"),
        Column("support_contact", _BOOL, "", "touches object index object - 1 at rest (False for object 0)"),
    ),
)

STACK_TRAJECTORY_V1 = McapProfile(
    name="stacking.trajectory",
    version=1,
    doc=(
        "Episodes of one shard played back to back: a SceneUpdate at each episode start draws every box as a"
        " cube in its body frame; FrameTransforms move the body frames at the recording rate, first while the"
        " stack settles (the placed box waits at its release pose), then after the release."
        " Frame ids: 'world', 'e<episode>/o<object>'."
    ),
    topics=(
        ("/scene", "foxglove.SceneUpdate", "the boxes, once per episode"),
        ("/tf", "foxglove.FrameTransforms", "world -> body poses at the recording rate"),
    ),
)

# The columns DBSCAN clusters on, in this order (all numeric, finite): the thesis's four
# (sec. 4.6), then whether the stack stood and where the placed box ended. stack_intact is
# 0/1 on purpose: the number of displaced members is ordinal (a gentle nudge of the top
# member and a toppled tower differ by a count or two), so with it DBSCAN chains the
# knocked-over stacks into the fell-off mode (1000 episodes: one mode of 629 failures);
# the binary jump keeps them apart (two modes, 457 and 168, each of one kind).
STACK_CLUSTER_FEATURES = (
    "hull_area_m2",
    "contacts_per_object",
    "height_change_sum_m",
    "ground_contacts",
    "stack_intact",
    "placed_above_top_m",
)

# Words for a mode's readable key (stages.modes.keys): column -> (word when the mode's
# mean is below the other failures', word when above), in priority order. Keys are
# built among failures only (success is its own mode), so a failure whose stack still
# stands is one where the placed box alone went wrong: it fell off.
STACK_FEATURE_WORDS = {
    "stack_intact": ("stack-knocked-over", "fell-off"),
    "ground_contacts": ("beside-stack", "scattered"),
    "placed_above_top_m": ("placed-low", "placed-high"),
    "height_change_sum_m": ("lost-height", "kept-height"),
    "hull_area_m2": ("compact", "spread-out"),
    "contacts_per_object": ("apart", "touching"),
}

STACK_FEATURES_V1 = TableSchema(
    name="stacking.features",
    version=1,
    doc=(
        "One row per episode with status 'ok': the judged placement is the placed box. Heights are world z, "
        "'initial' means the settled stack before the release."
    ),
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("object", _I64, "", "the placed box's object index (= n_stack)"),
        Column("placement", _STR, "", "stable placement id 'e<episode>/o<object>'"),
        Column("success", _BOOL, "",
               "the placed box rests wholly on the top member: touches it and no other box nor the ground, its "
               "centre lies over the top member's top face, and no stack member is displaced (SPEC A3)"),
        Column("hull_area_m2", _F64, "m^2", "area of the convex hull of every box centre in XY (0 for 2 boxes)"),
        Column("contacts_per_object", _F64, "", "touching box pairs at rest / number of boxes"),
        Column("height_change_sum_m", _F64, "m",
               "sum over boxes of final centre z minus its nominal z: a stack member's settled z; for the placed "
               "box, the settled stack top plus its final half height. ~0 when all rest as stacked, about minus "
               "the stack height when the placed box fell off, strongly negative when the stack came down"),
        Column("ground_contacts", _I64, "", "boxes touching the ground at rest (1 for an intact stack)"),
        Column("placed_above_top_m", _F64, "m", "placed box's lowest corner z minus the settled stack top (~0 on top)"),
        Column("placed_distance_xy_m", _F64, "m",
               "horizontal distance of the placed box's centre from the top member's settled centre"),
        Column("placed_ground_contact", _I64, "", "1 if the placed box touches the ground at rest"),
        Column("placed_tilt_deg", _F64, "deg", "angle between world up and the placed box's nearest axis"),
        Column("stack_displaced", _I64, "", f"stack members whose centre moved more than {DISPLACED_M} m"),
        Column("stack_intact", _I64, "", "1 if no stack member is displaced (stack_displaced == 0)"),
        Column("stack_max_drop_m", _F64, "m", "largest fall of a stack member's centre (initial z - final z)"),
        Column("stack_monotonic", _I64, "", "1 if the stack members' centre heights still increase with level"),
        Column("n_stack", _I64, "", "stack members"),
    ),
)

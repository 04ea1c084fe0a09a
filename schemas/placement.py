"""Episode and object tables of the placement tasks (``cuboid_placement`` and variants).

Frames: the world frame has z up with the ground plane at z = 0. The container frame has
its origin at the centre of the container's inner floor surface, x and y along the
container's inner length and width, z up. Lengths are metres, angles radians unless the
column name says otherwise.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import SIMULATED_EPISODE_COLUMNS, Column, McapProfile, TableSchema

_I64, _F64, _STR, _BOOL = pa.int64(), pa.float64(), pa.string(), pa.bool_()

EPISODE_STATUSES = ("ok", "diverged", "left_world", "timeout")

EPISODES_V1 = TableSchema(
    name="placement.episodes",
    version=1,
    doc="One row per simulated episode: its seed, every sampled parameter and how it ended.",
    columns=(
        *SIMULATED_EPISODE_COLUMNS,
        Column("container_x_m", _F64, "m", "container centre x, world frame"),
        Column("container_y_m", _F64, "m", "container centre y, world frame"),
        Column("container_yaw_rad", _F64, "rad", "container yaw about world z"),
        Column("container_scale_x", _F64, "", "scale factor of the nominal container along its x"),
        Column("container_scale_y", _F64, "", "scale factor along y"),
        Column("container_scale_z", _F64, "", "scale factor along z (height)"),
        Column("container_inner_x_m", _F64, "m", "inner length along container x"),
        Column("container_inner_y_m", _F64, "m", "inner width along container y"),
        Column("container_height_m", _F64, "m", "inner height from floor surface to rim"),
        Column("container_floor_z_m", _F64, "m", "world z of the inner floor surface"),
        Column("wall_thickness_m", _F64, "m", "thickness of walls and floor"),
    ),
)

OBJECTS_V1 = TableSchema(
    name="placement.objects",
    version=1,
    doc="One row per dropped object: sampled size and drop pose, final pose, speed and contacts at rest.",
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("object", _I64, "", "object index within the episode (0-based)"),
        Column("size_x_m", _F64, "m", "full side length along the object's x axis"),
        Column("size_y_m", _F64, "m", "full side length along y"),
        Column("size_z_m", _F64, "m", "full side length along z"),
        Column("mass_kg", _F64, "kg", "mass (uniform density)"),
        Column("drop_offset_x_m", _F64, "m", "sampled drop offset from the container centre, world x"),
        Column("drop_offset_y_m", _F64, "m", "sampled drop offset, world y"),
        Column("drop_z_m", _F64, "m", "release height of the centre, world z, after overlap rectification"),
        Column("drop_roll_rad", _F64, "rad", "sampled release roll (x-y-z Euler, extrinsic)"),
        Column("drop_pitch_rad", _F64, "rad", "sampled release pitch"),
        Column("drop_yaw_rad", _F64, "rad", "sampled release yaw"),
        Column("rectified_lift_m", _F64, "m", "height added to remove initial overlaps (0 if none)"),
        Column("final_x_m", _F64, "m", "final centre x, world frame"),
        Column("final_y_m", _F64, "m", "final centre y, world frame"),
        Column("final_z_m", _F64, "m", "final centre z, world frame"),
        Column("final_qw", _F64, "", "final orientation quaternion w (world frame)"),
        Column("final_qx", _F64, "", "final orientation quaternion x"),
        Column("final_qy", _F64, "", "final orientation quaternion y"),
        Column("final_qz", _F64, "", "final orientation quaternion z"),
        Column("final_speed_m_s", _F64, "m/s", "final linear speed of the centre"),
        Column("final_angular_speed_rad_s", _F64, "rad/s", "final angular speed"),
        Column("container_contacts", _I64, "", "number of container parts (floor, 4 walls) touched at rest"),
        Column("object_contacts", _I64, "", "number of other objects touched at rest"),
        Column("ground_contact", _BOOL, "", "touches the ground plane at rest"),
    ),
)

TRAJECTORY_V1 = McapProfile(
    name="placement.trajectory",
    version=1,
    doc=(
        "Episodes of one shard played back to back: a SceneUpdate at each episode start draws the"
        " container walls and the objects (cubes in their own frames); FrameTransforms move the"
        " object frames at the recording rate. Frame ids: 'world', 'e<episode>/container',"
        " 'e<episode>/o<object>'."
    ),
    topics=(
        ("/scene", "foxglove.SceneUpdate", "container and objects, once per episode"),
        ("/tf", "foxglove.FrameTransforms", "world -> object poses at the recording rate"),
    ),
)

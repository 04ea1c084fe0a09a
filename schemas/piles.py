"""Episode and object tables of the ``piles`` task (SPEC B; thesis ch. 5).

Frames: the world frame has z up with the ground plane at z = 0. An object's *body
frame* has its origin at the centre of the object's bounding box and its axes along the
box's edges (cylinders and pipes: the axis along body z); its *centre of mass* (COM)
is where uniform density puts it (a crate's lies below its box centre). Lengths are
metres, masses kilograms, angles radians, quaternions (w, x, y, z) in the world frame.

Shapes (``shape`` column) and what the size columns mean:

- ``box`` and ``beam``: solid cuboid of ``size_x_m x size_y_m x size_z_m`` (a beam is
  long along x); ``wall_m`` = 0;
- ``cylinder``: solid, diameter ``size_x_m`` = ``size_y_m``, length ``size_z_m`` (body z);
- ``pipe``: a hollow cylinder of outer diameter ``size_x_m``, length ``size_z_m`` and wall
  ``wall_m``, built of ``pipe_staves`` box staves (so its volume is a prism's);
- ``crate``: an open-topped box of outer size ``size_*_m`` with floor and four walls
  ``wall_m`` thick (five box geoms).
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import SIMULATED_EPISODE_COLUMNS, Column, McapProfile, TableSchema

_I64, _F64, _STR, _BOOL = pa.int64(), pa.float64(), pa.string(), pa.bool_()
_LIST_I64 = pa.list_(pa.int64())

SHAPES = ("box", "beam", "cylinder", "pipe", "crate")
#: ``supports`` / ``touching`` entry that stands for the ground plane.
GROUND_INDEX = -1

PILE_EPISODES_V1 = TableSchema(
    name="piles.episodes",
    version=1,
    doc="One row per simulated pile: seed, sampled pile parameters and how the settle ended.",
    columns=(
        *SIMULATED_EPISODE_COLUMNS,
        Column("ground_mu", _F64, "", "Coulomb friction coefficient of the ground geom"),
        Column("rolling_friction_m", _F64, "m", "rolling friction of cylinder and pipe geoms (MuJoCo condim 6)"),
        Column("pile_radius_m", _F64, "m", "drop positions ~ uniform in a disc of this radius about the origin"),
        Column("total_mass_kg", _F64, "kg", "sum of the object masses"),
    ),
)

PILE_OBJECTS_V1 = TableSchema(
    name="piles.objects",
    version=1,
    doc=("One row per object: shape, true mass and friction, drop pose, pose and COM at rest, and the "
         "contacts at rest (from MuJoCo after the settle)."),
    columns=(
        Column("episode", _I64, "", "episode index"),
        Column("object", _I64, "", "object index within the pile (0-based); MuJoCo body o<object>"),
        Column("shape", _STR, "", "box | beam | cylinder | pipe | crate (module docstring)"),
        Column("size_x_m", _F64, "m", "outer extent along body x (cylinder, pipe: diameter)"),
        Column("size_y_m", _F64, "m", "outer extent along body y (cylinder, pipe: diameter)"),
        Column("size_z_m", _F64, "m", "outer extent along body z (cylinder, pipe: length)"),
        Column("wall_m", _F64, "m", "wall thickness of a pipe or crate; 0 for solids"),
        Column("volume_m3", _F64, "m^3", "material volume (what the density fills)"),
        Column("mass_kg", _F64, "kg", "true mass (uniform density), as MuJoCo computed it"),
        Column("density_kg_m3", _F64, "kg/m^3", "mass / volume"),
        Column("mu", _F64, "", "sampled Coulomb friction coefficient of the object's geoms"),
        Column("drop_x_m", _F64, "m", "release position of the body frame, world x"),
        Column("drop_y_m", _F64, "m", "release position, world y"),
        Column("drop_z_m", _F64, "m", "release height, just above the pile dropped so far, world z"),
        Column("drop_qw", _F64, "", "release orientation quaternion w (uniform random rotation)"),
        Column("drop_qx", _F64, "", "release orientation quaternion x"),
        Column("drop_qy", _F64, "", "release orientation quaternion y"),
        Column("drop_qz", _F64, "", "release orientation quaternion z"),
        Column("final_x_m", _F64, "m", "body frame origin at rest, world x"),
        Column("final_y_m", _F64, "m", "body frame origin at rest, world y"),
        Column("final_z_m", _F64, "m", "body frame origin at rest, world z"),
        Column("final_qw", _F64, "", "orientation at rest, quaternion w (world frame)"),
        Column("final_qx", _F64, "", "orientation at rest, quaternion x"),
        Column("final_qy", _F64, "", "orientation at rest, quaternion y"),
        Column("final_qz", _F64, "", "orientation at rest, quaternion z"),
        Column("com_x_m", _F64, "m", "centre of mass at rest, world x"),
        Column("com_y_m", _F64, "m", "centre of mass at rest, world y"),
        Column("com_z_m", _F64, "m", "centre of mass at rest, world z"),
        Column("final_speed_m_s", _F64, "m/s", "linear speed of the COM at the end of the settle"),
        Column("final_angular_speed_rad_s", _F64, "rad/s", "angular speed at the end of the settle"),
        Column("contact_points", _I64, "", "MuJoCo contact points on the object at rest"),
        Column("ground_contact", _BOOL, "", "touches the ground plane at rest"),
        Column("touching", _LIST_I64, "", "indices of the other objects touched at rest (sorted)"),
        Column("supports", _LIST_I64, "",
               "what the object rests on at rest: object indices, -1 = ground (wrench-graph edges, sorted)"),
    ),
)

PILE_TRAJECTORY_V1 = McapProfile(
    name="piles.trajectory",
    version=1,
    doc=(
        "Piles of one shard played back to back: a SceneUpdate at each episode start draws every object "
        "as the boxes it is made of (a solid cylinder as its bounding box); FrameTransforms move the "
        "object frames at the recording rate. Frame ids: 'world', 'e<episode>/o<object>'."
    ),
    topics=(
        ("/scene", "foxglove.SceneUpdate", "objects, once per episode"),
        ("/tf", "foxglove.FrameTransforms", "world -> object poses at the recording rate"),
    ),
)

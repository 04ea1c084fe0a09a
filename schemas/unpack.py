"""Unpacking simulated piles: every extraction try, and every pile per strategy (SPEC B).

Forces in N along the world axes (z up) at the object's centre of mass; the torque is the
one that force makes at the top grasp (:func:`stages.piles.object_labels.top_grasp`);
work in J. No column holds NaN or an infinity.

``strategy``: ``planner`` (grasp candidate selection plus proprioceptive probing),
``top_first`` (highest object first, straight up at the capability limit) or ``random``
(random order, straight up at the capability limit).

Pile ``status``: ``cleared`` (every object extracted), ``stuck`` (objects left, none of
them extractable), ``max_tries`` (the try budget ran out), ``empty`` (no object) or
``diverged`` (the simulation blew up).
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

_I64, _F64, _STR, _BOOL = pa.int64(), pa.float64(), pa.string(), pa.bool_()

PILE_STATUSES = ("cleared", "stuck", "max_tries", "empty", "diverged")

UNPACK_TRIES_V1 = TableSchema(
    name="piles.unpack_tries",
    version=1,
    doc="One row per extraction try of every ok pile and strategy, in the order tried.",
    columns=(
        Column("episode", _I64, "", "episode (pile) index"),
        Column("strategy", _STR, "", "planner | top_first | random"),
        Column("try_index", _I64, "", "position of the try within the pile and strategy (0 first)"),
        Column("object", _I64, "", "object index within the pile"),
        Column("direction_x", _F64, "", "unit pull direction, world x"),
        Column("direction_y", _F64, "", "unit pull direction, world y"),
        Column("direction_z", _F64, "", "unit pull direction, world z (up)"),
        Column("force_n", _F64, "N", "force applied at the COM along the direction (the wrench's force)"),
        Column("torque_nm", _F64, "N m", "|torque| of that force at the top grasp"),
        Column("predicted_n", _F64, "N", "planner: extraction force of the GPIS (0 for the baselines)"),
        Column("capability_n", _F64, "N", "largest force along the direction within the grasp limits"),
        Column("success", _BOOL, "", "the object moved past stiction.pull.threshold_m and was taken out"),
        Column("pull_status", _STR, "", "moved | not_moved | unstable | diverged (stages.tasks.piles.pull)"),
        Column("probe_count", _I64, "", "failed tries on this object since the pile last changed, before this one"),
        Column("work_j", _F64, "J", "force times the COM displacement along the direction during the try"),
    ),
)

UNPACK_PILES_V1 = TableSchema(
    name="piles.unpack_piles",
    version=1,
    doc="One row per ok pile and strategy: how the unpacking went.",
    columns=(
        Column("episode", _I64, "", "episode (pile) index"),
        Column("strategy", _STR, "", "planner | top_first | random"),
        Column("status", _STR, "", " | ".join(PILE_STATUSES) + " (module docstring)"),
        Column("n_objects", _I64, "", "objects in the pile"),
        Column("extracted", _I64, "", "objects taken out"),
        Column("tries", _I64, "", "extraction tries"),
        Column("failed_tries", _I64, "", "tries that did not move the object"),
        Column("work_j", _F64, "J", "sum of the tries' work"),
        Column("immovable", _I64, "", "objects left in the pile at the end"),
    ),
)

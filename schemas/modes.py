"""Failure modes: placement -> mode key (Parquet) and the mode catalogue (JSON).

Mode keys are short readable slugs (``outside-below-rim``), stable across rebuilds; the
reserved keys are ``success`` (the instructor's success rule) and ``noise`` (DBSCAN
outliers: low-density failures that belong to no mode).
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

SUCCESS = "success"
NOISE = "noise"

MODES_V1 = TableSchema(
    name="placement.modes",
    version=1,
    doc="The mode of every judged placement.",
    columns=(
        Column("placement", pa.string(), "", "placement id 'e<episode>/o<object>'"),
        Column("episode", pa.int64(), "", "episode index"),
        Column("object", pa.int64(), "", "object index within the episode"),
        Column("mode", pa.string(), "", "mode key, 'success', or 'noise' (an outlier, not a mode)"),
    ),
)

# modes.json carries {"schema": MODES_JSON_SCHEMA, "version": MODES_JSON_VERSION, ...}.
MODES_JSON_SCHEMA = "placement.modes_catalogue"
MODES_JSON_VERSION = 1

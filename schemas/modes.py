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

ENRICH_PROPOSAL_V1 = TableSchema(
    name="placement.enrich_proposal",
    version=1,
    doc="How every extra episode of stage enrich was drawn: its acceptance and importance weight.",
    columns=(
        Column("episode", pa.int64(), "", "episode id (ENRICHED_FIRST_EPISODE + candidate)"),
        Column("candidate", pa.int64(), "", "index k of the candidate in the stream '<task>.enrich'"),
        Column("round", pa.int64(), "", "the round that drew it"),
        Column("acceptance", pa.float64(), "", "a(x): probability the round kept this candidate"),
        Column("mean_acceptance", pa.float64(), "", "Z: mean a(x) over every candidate the round screened"),
        Column("proposal_ratio", pa.float64(), "", "q(x) / p(x) = a(x) / Z, proposal over nominal density"),
        Column("importance_weight", pa.float64(), "", "p(x) / q(x) = Z / a(x)"),
        Column("validation", pa.bool_(), "", "on the validation side (enrich.validation_share)"),
    ),
)

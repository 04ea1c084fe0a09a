"""Corrective actions tried in simulation: one row per trial (Parquet) and the per-mode summary (JSON).

A trial is one primitive acting once on one failed placement's final scene; the trial
is judged by the task's own success rule when its settle ends ``ok``, and otherwise keeps
its status and is left out of the rates (counted in the summary).
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

ACTION_TRIALS_V1 = TableSchema(
    name="placement.action_trials",
    version=1,
    doc="Every trial of a corrective-action primitive on a failed placement.",
    columns=(
        Column("placement", pa.string(), "", "placement id 'e<episode>/o<object>'"),
        Column("episode", pa.int64(), "", "episode index"),
        Column("object", pa.int64(), "", "index of the judged object within the episode"),
        Column("mode", pa.string(), "", "the placement's failure mode key (modes.parquet)"),
        Column("primitive", pa.string(), "", "registered primitive name (stages.actions)"),
        Column("trial", pa.int64(), "", "trial index of this primitive on this placement"),
        Column("status", pa.string(), "", "settle status after the action: ok, timeout, diverged or left_world"),
        Column("success", pa.bool_(), "", "the task's success rule after the action; null unless status is ok"),
        Column("new_mode", pa.string(), "",
               "'success', else the mode whose centroid (standardised) is nearest; null unless status is ok"),
        Column("cost_s", pa.float64(), "s", "the primitive's effort figure (actions.primitives.<name>.cost_s)"),
        Column("sampled", pa.string(), "", "JSON object of the values the primitive drew, each key ending in its unit"),
    ),
)

# summary.json carries {"schema": ACTIONS_SUMMARY_SCHEMA, "version": ACTIONS_SUMMARY_VERSION, ...}.
ACTIONS_SUMMARY_SCHEMA = "placement.actions_summary"
ACTIONS_SUMMARY_VERSION = 1

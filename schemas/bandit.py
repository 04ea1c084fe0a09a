"""Tables of stage ``bandit`` (SPEC C, thesis ch. 3): per-step traces and summaries.

Mobility costs are in kJ/m (energy per metre travelled), excavation costs in kJ/cm^3
(energy per cubic centimetre removed). Disappointment ``D`` is a sum of per-step
deviations, so it carries the cost unit; its slope is in that unit per step. Bands and
intervals are two-sided at ``bandit.confidence`` (default 95 %) for the mean over runs.
Policies: ``epsilon_greedy``, ``ucb1``, ``piu``, ``piu_ed``.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

_I64, _F64, _STR, _BOOL = pa.int64(), pa.float64(), pa.string(), pa.bool_()
KJ_M, KJ_CM3 = "kJ/m", "kJ/cm^3"


def _band(prefix: str, unit: str, what: str) -> tuple[Column, ...]:
    return (
        Column(f"{prefix}_mean", _F64, unit, f"{what}: mean over runs"),
        Column(f"{prefix}_lo", _F64, unit, f"{what}: lower end of the confidence interval of the mean"),
        Column(f"{prefix}_hi", _F64, unit, f"{what}: upper end of the confidence interval of the mean"),
    )


MOBILITY_TRACE_V1 = TableSchema(
    name="bandit.mobility_trace",
    version=1,
    doc="Mobility study (thesis fig. 3.6): one row per scenario, policy and step, over all runs.",
    columns=(
        Column("scenario", _STR, "", "stationary_/step_to_/drift_to_ + optimal/suboptimal (see stages.bandit.params)"),
        Column("policy", _STR, "", "epsilon_greedy, ucb1, piu or piu_ed"),
        Column("step", _I64, "", "decision step t, from 0"),
        *_band("disappointment", KJ_M, "cumulative disappointment D(t) after step t"),
        Column("increment_mean", _F64, KJ_M, "mean per-step disappointment Delta(t) - lambda 1{a(t)=P}"),
        Column("preferred_share", _F64, "", "share of runs playing the preferred mode at step t"),
        Column("optimal_share", _F64, "", "share of runs playing the OMAB-optimal mode at step t"),
    ),
)

MOBILITY_SUMMARY_V1 = TableSchema(
    name="bandit.mobility_summary",
    version=1,
    doc="Mobility study: one row per scenario and policy.",
    columns=(
        Column("scenario", _STR, "", "scenario name"),
        Column("policy", _STR, "", "policy name"),
        Column("runs", _I64, "", "independent runs averaged"),
        *_band("final_disappointment", KJ_M, "disappointment after the last step"),
        *_band("slope", "kJ/m/step", "slope of D over the final slope_window steps"),
        Column("slope_window", _I64, "", "steps of the slope window (the last ones)"),
        Column("change_step", _I64, "", "first step of the change; null when stationary"),
        Column("adaptation_steps", _I64, "",
               "steps from change_step until adapted (stages.bandit.metrics); null: stationary or never"),
        Column("preferred_share_final", _F64, "", "share of plays on the preferred mode in the slope window"),
        Column("optimal_share_final", _F64, "", "share of plays on the OMAB-optimal mode in the slope window"),
    ),
)

EXCAVATION_TRACE_V1 = TableSchema(
    name="bandit.excavation_trace",
    version=1,
    doc="Excavation study (thesis sec. 3.7): one row per policy, run and step on the scripted substrate.",
    columns=(
        Column("policy", _STR, "", "policy name"),
        Column("run", _I64, "", "run index"),
        Column("step", _I64, "", "decision step t, from 0"),
        Column("action", _STR, "", "mode played (a key of bandit.excavation.nominal_costs)"),
        Column("crust_intact", _BOOL, "", "the crust was still unbroken when the step began"),
        Column("cost", _F64, KJ_CM3, "measured cost c(t)"),
        Column("deviation", _F64, KJ_CM3, "Delta(t) = c(t) - nominal cost of the mode played"),
        Column("disappointment", _F64, KJ_CM3, "cumulative disappointment D(t) after step t"),
        Column("signal_change", _F64, "RGB", "||phi(t+1) - phi(t)||: change of the mean ROI colour over the step"),
        Column("update_rate", _F64, "",
               "rate of the value update (alpha or alpha^phi); null for the sample-mean policies"),
        Column("action_values", pa.list_(_F64), KJ_CM3,
               "Q_i after learning from step t, in the order of bandit.excavation.nominal_costs"),
    ),
)

EXCAVATION_SUMMARY_V1 = TableSchema(
    name="bandit.excavation_summary",
    version=1,
    doc="Excavation study: one row per policy; action sequences against the thesis's figs. 3.10 and 3.13.",
    columns=(
        Column("policy", _STR, "", "policy name"),
        Column("runs", _I64, "", "independent runs"),
        Column("sequence", _STR, "", "most common first sequence_length modes, comma-separated"),
        Column("sequence_share", _F64, "", "share of runs that played that sequence"),
        Column("thesis_sequence", _STR, "", "the thesis's sequence for this policy; null where it shows none"),
        Column("thesis_share", _F64, "", "share of runs that played the thesis's sequence; null where none"),
        Column("run0_sequence", _STR, "", "every mode of run 0, comma-separated"),
        Column("crust_broken_share", _F64, "", "share of runs that broke the crust by the last step"),
        *_band("final_disappointment", KJ_CM3, "disappointment after the last step"),
    ),
)

SCHEMAS = (MOBILITY_TRACE_V1, MOBILITY_SUMMARY_V1, EXCAVATION_TRACE_V1, EXCAVATION_SUMMARY_V1)

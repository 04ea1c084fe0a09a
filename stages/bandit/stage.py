"""Stage ``bandit``: the obedient multi-armed bandit's benchmark studies (SPEC C, thesis ch. 3).

Runs the four policies (:mod:`stages.bandit.policies`) on the mobility scenarios of
thesis fig. 3.6 and on the scripted excavation substrate of sec. 3.7, and writes
``datasets/bandit/`` as a whole (schemas in :mod:`schemas.bandit`):

- ``mobility_trace.parquet``, ``mobility_summary.parquet``: kJ/m;
- ``excavation_trace.parquet``, ``excavation_summary.parquet``: kJ/cm^3;
- ``plots/mobility.csv``, ``plots/excavation.csv`` (step, policy, scenario, mean, lo, hi)
  and one wide file per scenario (step, then one column per policy) for ``dvc plots``;
- ``mobility.png``, ``excavation.png``: mean disappointment with confidence bands.

Importing this module registers the stage and its ``bandit`` params section.
Recipe: ``outcome run bandit --set bandit.runs=5000 --set bandit.mobility.noise_cv=1``.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from matplotlib.figure import Figure  # no pyplot: no global backend or figure state

from pipeline.artefacts import write_parquet
from pipeline.atomic import staged_dir
from pipeline.params import params_hash
from pipeline.paths import BANDIT_DIR
from pipeline.provenance import Provenance
from pipeline.stage import StageContext
from schemas.bandit import EXCAVATION_SUMMARY_V1, EXCAVATION_TRACE_V1, MOBILITY_SUMMARY_V1, MOBILITY_TRACE_V1
from stages.bandit import metrics
from stages.bandit.environments import ExcavationEnvironment, MobilityEnvironment
from stages.bandit.params import BanditParams, ExcavationParams, MobilityParams
from stages.bandit.policies import Policy, Rollout, make_policies, simulate

STAGE = "bandit"
MOBILITY_STUDY, EXCAVATION_STUDY = 0, 1  # keys of the studies' seed streams
THESIS_SEQUENCES = {  # thesis figs. 3.10 and 3.13
    "piu": ("raking", "sweeping", "chomping", "chomping"),
    "piu_ed": ("raking", "sweeping", "chomping", "raking"),
}
LABELS = {"epsilon_greedy": "ε-greedy", "ucb1": "UCB1", "piu": "PIU", "piu_ed": "PIU-ED"}


def _policies(env: MobilityEnvironment | ExcavationEnvironment, study: MobilityParams | ExcavationParams,
              params: BanditParams) -> list[Policy]:
    return make_policies(env.nominal, env.preferred, study.preference_lambda, study.epsilon, study.alpha,
                         params.psi, params.signal_scale)


def simulate_mobility(params: BanditParams) -> tuple[MobilityEnvironment, dict[str, Rollout]]:
    """Every policy on every mobility scenario, ``params.runs`` runs each."""
    env = MobilityEnvironment(params.mobility, params.runs)
    return env, simulate(env, _policies(env, params.mobility, params), params.seed, MOBILITY_STUDY)


def simulate_excavation(params: BanditParams) -> tuple[ExcavationEnvironment, dict[str, Rollout]]:
    """Every policy on the scripted substrate, ``params.runs`` runs, values recorded."""
    env = ExcavationEnvironment(params.excavation, params.runs)
    return env, simulate(env, _policies(env, params.excavation, params), params.seed, EXCAVATION_STUDY, record=True)


def _by_run(a: np.ndarray) -> np.ndarray:
    """``(T, R)`` step-major -> flat run-major rows (run 0's steps first)."""
    return np.ascontiguousarray(np.swapaxes(a, 0, 1)).reshape(-1)


def excavation_figures(env: ExcavationEnvironment, rollouts: dict[str, Rollout], params: BanditParams,
                       ) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, tuple]]:
    """Trace columns (policy, run, step order), summary rows and D curves (kJ/cm^3) of the excavation study."""
    e, names = params.excavation, np.array(env.actions)
    trace: dict[str, list] = {c: [] for c in EXCAVATION_TRACE_V1.column_names()}
    rows, curves = [], {}
    steps, runs = env.steps, env.runs
    for name, r in rollouts.items():
        cumulative = metrics.disappointment(r.deviations, r.actions, env.preferred, e.preference_lambda)
        intact = metrics.crust_before(r.actions, env.breaks)
        trace["policy"].append(np.full(steps * runs, name))
        trace["run"].append(np.repeat(np.arange(runs), steps))
        trace["step"].append(np.tile(np.arange(steps), runs))
        trace["action"].append(names[_by_run(r.actions)])
        trace["crust_intact"].append(_by_run(intact))
        trace["cost"].append(_by_run(env.nominal[r.actions] + r.deviations))
        trace["deviation"].append(_by_run(r.deviations))
        trace["disappointment"].append(_by_run(cumulative))
        trace["signal_change"].append(_by_run(r.signal_change))
        trace["update_rate"].append(_by_run(r.rates))
        trace["action_values"].append(np.transpose(r.values, (2, 0, 1)).reshape(-1))  # (T, A, R) -> (R, T, A)
        mean, lo, hi = metrics.mean_band(cumulative, params.confidence)
        curves[name] = (mean, lo, hi)
        sequence, share = metrics.modal_sequence(r.actions, e.sequence_length)
        thesis = THESIS_SEQUENCES.get(name)
        thesis_ok = thesis is not None and len(thesis) <= steps and set(thesis) <= set(env.actions)
        rows.append({
            "policy": name, "runs": runs, "sequence": ",".join(names[list(sequence)]), "sequence_share": share,
            "thesis_sequence": ",".join(thesis) if thesis_ok else None,
            "thesis_share": metrics.sequence_share(r.actions, tuple(env.actions.index(a) for a in thesis))
            if thesis_ok else None,
            "run0_sequence": ",".join(names[r.actions[:, 0]]),
            "crust_broken_share": float(np.mean(~intact[-1] | env.breaks[r.actions[-1]])),
            "final_disappointment_mean": float(mean[-1]), "final_disappointment_lo": float(lo[-1]),
            "final_disappointment_hi": float(hi[-1]),
        })
    columns: dict[str, Any] = {k: np.concatenate(v) for k, v in trace.items()}
    rates = columns["update_rate"]
    columns["update_rate"] = pa.array(rates, mask=np.isnan(rates))  # sample-mean policies have no rate: null
    values = columns.pop("action_values")
    offsets = np.arange(0, values.size + 1, len(env.actions), dtype=np.int32)
    columns["action_values"] = pa.ListArray.from_arrays(pa.array(offsets), pa.array(values))
    return columns, rows, curves


def _table(columns: dict[str, Any]) -> pa.Table:
    return pa.table({k: v if isinstance(v, pa.Array) else pa.array(v) for k, v in columns.items()})


def _write_csv(path: Path, header: list[str], rows: Iterable[Iterable[Any]]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def write_plot_data(folder: Path, study: str, curves: dict[str, dict[str, tuple]]) -> list[Path]:
    """Long ``plots/<study>.csv`` and one wide ``plots/<study>_<scenario>.csv`` per scenario.

    ``curves`` maps scenario -> policy -> (mean, lo, hi) arrays over steps.
    """
    folder.mkdir(parents=True, exist_ok=True)
    long = [(t, policy, scenario, _fmt(m[t]), _fmt(lo[t]), _fmt(hi[t]))
            for scenario, by_policy in curves.items() for policy, (m, lo, hi) in by_policy.items()
            for t in range(len(m))]
    written = [folder / f"{study}.csv"]
    _write_csv(written[0], ["step", "policy", "scenario", "mean", "lo", "hi"], long)
    for scenario, by_policy in curves.items():
        path = folder / f"{study}_{scenario}.csv"
        steps = len(next(iter(by_policy.values()))[0])
        means = [c[0] for c in by_policy.values()]
        _write_csv(path, ["step", *by_policy], ([t, *(_fmt(m[t]) for m in means)] for t in range(steps)))
        written.append(path)
    return written


def _curve_panel(ax, title: str, unit: str, by_policy: dict[str, tuple]) -> None:
    for policy, (mean, lo, hi) in by_policy.items():
        steps = np.arange(len(mean))
        # PIU-ED dashed: without signal jumps it lies on PIU, and both must stay visible.
        (line,) = ax.plot(steps, mean, label=LABELS.get(policy, policy), lw=1.4, ls="--" if policy == "piu_ed" else "-")
        ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.25, lw=0)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set(title=title.replace("_", " "), xlabel="step", ylabel=f"disappointment [{unit}]")
    ax.legend(fontsize=8)


def plot_mobility(path: Path, title: str, curves: dict[str, dict[str, tuple]]) -> None:
    """One PNG: a panel per scenario (as thesis fig. 3.6) of mean D per policy with its band."""
    rows = -(-len(curves) // 2)
    fig = Figure(figsize=(11.0, 3.4 * rows), layout="constrained")
    axes = fig.subplots(rows, 2, squeeze=False).ravel()
    for ax, (scenario, by_policy) in zip(axes, curves.items()):
        _curve_panel(ax, scenario, "kJ/m", by_policy)
    for ax in axes[len(curves):]:
        ax.set_visible(False)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)


def plot_excavation(path: Path, title: str, curves: dict[str, tuple], env: ExcavationEnvironment,
                    rollouts: dict[str, Rollout]) -> None:
    """One PNG: mean D with bands, then run 0's action values of PIU and PIU-ED (figs. 3.9, 3.12)."""
    shown = [p for p in ("piu", "piu_ed") if p in rollouts]
    fig = Figure(figsize=(5.0 * (1 + len(shown)), 4.0), layout="constrained")
    axes = fig.subplots(1, 1 + len(shown), squeeze=False).ravel()
    _curve_panel(axes[0], "disappointment", "kJ/cm³", curves)
    for ax, policy in zip(axes[1:], shown):
        r = rollouts[policy]
        # Q(t) is what step t is chosen from: the prior Q(0) = -lambda 1{i = P}, then the
        # values after learning from each step.
        prior = np.where(np.arange(len(env.actions)) == env.preferred, -env.params.preference_lambda, 0.0)
        values = np.vstack([prior, r.values[:-1, :, 0]])
        steps = np.arange(env.steps)
        for i, action in enumerate(env.actions):
            ax.plot(steps, values[:, i], marker="o", ms=3, label=action)
        ax.set_xticks(steps, labels=[f"{t}\n{env.actions[a]}" for t, a in enumerate(r.actions[:, 0])], fontsize=7)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set(title=f"{LABELS[policy]}, run 0: action values Q(t)", xlabel="step and mode played",
               ylabel="Q [kJ/cm³]")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)


def run(ctx: StageContext) -> dict[str, Any]:
    """Run both studies and write ``datasets/bandit``; returns readable figures."""
    params: BanditParams = ctx.params.bandit
    provenance = Provenance(schema="", schema_version=0, stage=STAGE, params_hash=params_hash(params))
    final = ctx.root / BANDIT_DIR
    env, rollouts = simulate_mobility(params)
    trace, rows = metrics.mobility_figures(env, rollouts, params)
    del rollouts  # the per-run arrays are large; only their summaries are kept
    x_env, x_rollouts = simulate_excavation(params)
    x_trace, x_rows, x_curves = excavation_figures(x_env, x_rollouts, params)
    curves: dict[str, dict[str, tuple]] = {}
    for s, p in dict.fromkeys(zip(trace["scenario"], trace["policy"])):
        pick = (trace["scenario"] == s) & (trace["policy"] == p)
        curves.setdefault(str(s), {})[str(p)] = tuple(trace[f"disappointment_{k}"][pick] for k in ("mean", "lo", "hi"))
    with staged_dir(final) as out:
        write_parquet(out / "mobility_trace.parquet", _table(trace), MOBILITY_TRACE_V1, provenance)
        write_parquet(out / "mobility_summary.parquet", pa.Table.from_pylist(rows), MOBILITY_SUMMARY_V1, provenance)
        write_parquet(out / "excavation_trace.parquet", _table(x_trace), EXCAVATION_TRACE_V1, provenance)
        write_parquet(out / "excavation_summary.parquet", pa.Table.from_pylist(x_rows), EXCAVATION_SUMMARY_V1,
                      provenance)
        write_plot_data(out / "plots", "mobility", curves)
        write_plot_data(out / "plots", "excavation", {"crust_then_sand": x_curves})
        m = params.mobility
        plot_mobility(out / "mobility.png", f"Mobility modes, {params.runs} runs per scenario "
                      f"(ε={m.epsilon}, α={m.alpha}, λ={m.preference_lambda} kJ/m)", curves)
        plot_excavation(out / "excavation.png", f"Excavation: crust, then sand ({params.runs} runs)", x_curves,
                        x_env, x_rollouts)
    return _report(rows, x_rows, params, final, ctx.root)


def _report(rows: list[dict], x_rows: list[dict], params: BanditParams, final: Path, root: Path) -> dict[str, Any]:
    report: dict[str, Any] = {"mobility": f"{params.runs} runs x {len(params.mobility.scenarios)} scenarios x "
                                          f"{len(LABELS)} policies x {params.mobility.steps} steps"}
    for scenario in params.mobility.scenarios:
        mine = [r for r in rows if r["scenario"] == scenario]
        text = ", ".join(f"{LABELS[r['policy']]} {r['final_disappointment_mean']:.0f}" for r in mine)
        if mine[0]["change_step"] is not None:
            after = [("never" if r["adaptation_steps"] is None else r["adaptation_steps"]) for r in mine]
            text += "; adapts after " + ", ".join(f"{LABELS[r['policy']]} {a}" for r, a in zip(mine, after))
        report[f"{scenario}: D (kJ/m)"] = text
    for r in x_rows:
        share = r["thesis_share"]
        verdict = "" if r["thesis_sequence"] is None else f" (the thesis's sequence in {share:.0%} of runs)"
        report[f"excavation {LABELS[r['policy']]}"] = r["sequence"].replace(",", ", ") + verdict
    report["written to"] = str(final.relative_to(root)) if final.is_relative_to(root) else str(final)
    return report


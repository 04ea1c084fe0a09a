"""The measured corrective actions beside the labeller's choice, for ``outcome modes``, ``outcome
label``, ``outcome report`` and ``outcome predict``.

Stage ``actions`` writes, per mode and tried primitive, P(success) with its 95 % Wilson
interval and the mean cost (``datasets/<task>/actions/summary.json``,
:mod:`stages.modes.action_summary`). A label whose primitive is *measurably worse* than the
mode's best, its interval's upper bound below the best's lower bound, is flagged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipeline.paths import TaskPaths
from stages.modes.action_summary import read_summary


def summary_of(paths: TaskPaths) -> dict[str, Any] | None:
    """The task's actions summary, or None before stage ``actions`` has run."""
    path = paths.actions_dir / "summary.json"
    return read_summary(path) if path.exists() else None


def by_mode(summary: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """Mode key -> its entry of the summary (``primitives``, ``best``, ``recommended``); none: {}."""
    return {} if summary is None else {mode["key"]: mode for mode in summary["modes"]}


def figures_of(mode: dict[str, Any] | None, primitive: str | None) -> dict[str, Any] | None:
    """The measured figures of ``primitive`` on ``mode``, or None when it was not tried there."""
    if mode is None or primitive is None:
        return None
    return next((f for f in mode["primitives"] if f["primitive"] == primitive), None)


def rate(figures: dict[str, Any]) -> str:
    """``P [low, high]`` as percentages, or ``nothing judged``."""
    if not figures["judged"]:
        return "nothing judged"
    low, high = figures["ci95"]
    return f"{figures['p_success']:.1%} [{low:.1%}, {high:.1%}]"


def rate_line(figures: dict[str, Any]) -> str:
    """``name P [low, high] of n judged trials, cost C s``."""
    cost = "" if figures["mean_cost_s"] is None else f", cost {figures['mean_cost_s']:g} s"
    return f"{figures['primitive']} {rate(figures)} of {figures['judged']} judged trials{cost}"


def measurably_worse(mode: dict[str, Any] | None, primitive: str | None) -> dict[str, Any] | None:
    """The mode's best primitive's figures when ``primitive``'s interval lies wholly below the best's
    (its upper bound under the best's lower bound), else None (also when either was not judged)."""
    chosen, best = figures_of(mode, primitive), figures_of(mode, mode["best"] if mode else None)
    if chosen is None or best is None or not chosen["judged"] or not best["judged"]:
        return None
    return best if chosen["ci95"][1] < best["ci95"][0] else None


def worse_warning(key: str, primitive: str, mode: dict[str, Any]) -> str | None:
    """The warning line for a label whose primitive is measurably worse than the mode's best, or None."""
    better = measurably_worse(mode, primitive)
    if better is None:
        return None
    chosen = figures_of(mode, primitive)
    return (f"mode {key}: the label's primitive {primitive} ({rate(chosen)}) is measurably worse than "
            f"{better['primitive']} ({rate(better)})")


def not_tried(key: str, primitive: str, summary_path: Path) -> str:
    return f"mode {key}: the label's primitive {primitive} was not tried on this mode ({summary_path})"

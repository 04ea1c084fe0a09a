"""The per-mode summary of the corrective-action trials: rates with Wilson intervals and a
recommendation, written as ``datasets/<task>/actions/summary.json`` and read by ``outcome modes``."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

from pipeline.errors import SchemaError
from schemas.actions import ACTIONS_SUMMARY_SCHEMA, ACTIONS_SUMMARY_VERSION
from stages.models.metrics import wilson

INTERVAL_DOC = ("95 % Wilson score interval of P(success) over the judged trials, the trials counted as "
                "independent (several trials share a placement, so the interval is narrower than one over placements)")


def primitive_summary(name: str, rows: list[dict]) -> dict[str, Any]:
    """One primitive's figures on one mode, from its trial rows (``ACTION_TRIALS_V1`` rows)."""
    judged = [r for r in rows if r["status"] == "ok"]
    successes = sum(bool(r["success"]) for r in judged)
    low, high = wilson(successes, len(judged))
    return {
        "primitive": name, "trials": len(rows), "judged": len(judged),
        "excluded": dict(sorted(Counter(r["status"] for r in rows if r["status"] != "ok").items())),
        "successes": successes,
        "p_success": round(successes / len(judged), 6) if judged else None,
        "ci95": [round(low, 6), round(high, 6)],
        "mean_cost_s": round(sum(r["cost_s"] for r in rows) / len(rows), 6) if rows else None,
        "new_modes": dict(sorted(Counter(r["new_mode"] for r in judged).items())),
    }


def recommend(figures: list[dict], tolerance: float) -> tuple[str | None, str | None]:
    """(best, recommended): the best has the highest P(success) (ties: the higher lower bound);
    the recommended is the cheapest whose lower bound is within ``tolerance`` of the best's
    lower bound (ties: the higher rate, then the name). None when nothing was judged."""
    judged = [f for f in figures if f["judged"]]
    if not judged:
        return None, None
    best = max(judged, key=lambda f: (f["p_success"], f["ci95"][0], f["primitive"]))
    near = [f for f in judged if f["ci95"][0] >= best["ci95"][0] - tolerance]
    chosen = min(near, key=lambda f: (f["mean_cost_s"], -f["p_success"], f["primitive"]))
    return best["primitive"], chosen["primitive"]


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    Path(path).write_text(json.dumps({"schema": ACTIONS_SUMMARY_SCHEMA, "version": ACTIONS_SUMMARY_VERSION,
                                      **summary}, indent=2) + "\n")


def read_summary(path: Path) -> dict[str, Any]:
    """The summary at ``path``; an unreadable or other-version file is a :class:`SchemaError`."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise SchemaError(f"{path}: not a readable actions summary ({error})") from None
    found = (data.get("schema"), data.get("version")) if isinstance(data, dict) else (None, None)
    if found != (ACTIONS_SUMMARY_SCHEMA, ACTIONS_SUMMARY_VERSION):
        raise SchemaError(f"{path}: found schema {found[0]}@{found[1]}, expected "
                          f"{ACTIONS_SUMMARY_SCHEMA}@{ACTIONS_SUMMARY_VERSION}; rebuild it with outcome run actions")
    return data

"""The summary of stage ``enrich``: per mode its images before and after, and the nominal share
read back from the extra episodes, written as ``datasets/<task>/enriched/summary.json`` and
read by ``outcome modes``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.atomic import atomic_path
from pipeline.errors import SchemaError
from stages.models.metrics import wilson
from stages.modes import proposal

SUMMARY_SCHEMA = "placement.enrich_summary"
SUMMARY_VERSION = 1
AGREEMENT_DOC = ("the nominal share and the share reweighted from the extra episodes alone (self-normalised "
                 "importance weights) agree when their 95 % Wilson intervals overlap; the reweighted interval "
                 "is over the effective sample size (sum w)^2 / sum w^2")


def summarise(task: str, params: Any, needed: list[str], placements: Any, tables: list[tuple], rounds: list[dict],
              n_nominal: int) -> dict[str, Any]:
    """The summary: rounds, and per mode its training and validation images (nominal plus
    extra), its nominal share with interval, its share in the enriched set, and the nominal
    share reweighted from the extra placements (``AGREEMENT_DOC``)."""
    extra_modes: list[str] = []
    extra_weights: list[float] = []
    for _, _, _, modes, prop in tables:
        weight_of = dict(zip(prop.column("episode").to_pylist(), prop.column("importance_weight").to_pylist()))
        extra_modes.extend(modes.column("mode").to_pylist())
        extra_weights.extend(weight_of[e] for e in modes.column("episode").to_pylist())
    modes: dict[str, Any] = {}
    total = len(placements.modes)
    for mode in needed:
        train, val = placements.counts(mode)
        nominal_n = placements.modes[:n_nominal].count(mode)  # the nominal placements come first
        low, high = wilson(nominal_n, n_nominal)
        share, (w_low, w_high), n_eff = proposal.weighted_share(extra_modes, np.asarray(extra_weights), mode)
        row = {
            "train": train, "validation": val, "extra": extra_modes.count(mode), "nominal": nominal_n,
            "reached": train >= params.min_images_per_mode and val >= params.min_validation_per_mode,
            "nominal_share": round(nominal_n / n_nominal, 6) if n_nominal else 0.0, "nominal_interval": [round(low, 6), round(high, 6)],
            "enriched_share": round(placements.modes.count(mode) / total, 6) if total else 0.0,
        }
        if extra_modes:
            row.update(reweighted_share=round(share, 6), reweighted_interval=[round(w_low, 6), round(w_high, 6)],
                       effective_placements=round(n_eff, 1), agrees=bool(w_low <= high and low <= w_high))
        modes[mode] = row
    return {
        "task": task, "extra_episodes": sum(len(t[0]) for t in tables), "extra_placements": len(extra_modes),
        "nominal_placements": n_nominal, "max_episodes": params.max_episodes,
        "minimum": {"train": params.min_images_per_mode, "validation": params.min_validation_per_mode},
        "agreement": AGREEMENT_DOC, "rounds": rounds, "modes": modes,
    }


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(json.dumps({"schema": SUMMARY_SCHEMA, "version": SUMMARY_VERSION, **summary}, indent=2))


def read_summary(path: Path) -> dict[str, Any] | None:
    """The summary at ``path``, or None when there is none; another version is a SchemaError."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise SchemaError(f"{path}: not a readable enrich summary ({error})") from None
    if not isinstance(data, dict) or (data.get("schema"), data.get("version")) != (SUMMARY_SCHEMA, SUMMARY_VERSION):
        raise SchemaError(f"{path}: expected {SUMMARY_SCHEMA}@{SUMMARY_VERSION}; rebuild it with outcome run enrich")
    return data

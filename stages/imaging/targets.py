"""The image targets of ``preprocess``: which mode each judged placement fell into, and the class names.

With ``datasets/<task>/modes/modes.parquet`` (stage ``modes``) a placement's class is its
mode, and the extra episodes of stage ``enrich`` (``enriched/modes.parquet``) add theirs;
without it the targets fall back to the instructor's rule, classes ``success`` and
``failure`` from ``features.parquet``.
"""

from __future__ import annotations

from pipeline.artefacts import read_parquet
from pipeline.provenance import file_digest
from schemas.modes import MODES_V1

FALLBACK_CLASSES = ("success", "failure")


def mode_names(modes: list[str]) -> list[str]:
    """Class names of the modes: ``success`` first, failure keys sorted, ``noise`` last."""
    unique = set(modes)
    failures = sorted(unique - {"success", "noise"})
    return [m for m in ("success",) if m in unique] + failures + [m for m in ("noise",) if m in unique]


def placement_modes(paths, task) -> tuple[dict[tuple[int, int], str], list[str], str, dict[str, str]]:
    """Mode of every judged placement, the mode class names, the source and input hashes."""
    features = read_parquet(paths.features, task.features_schema).select(["episode", "object", "success"])
    inputs = {paths.features: file_digest(paths.features)}
    modes_table = paths.modes_dir / "modes.parquet"
    if modes_table.exists():
        table = read_parquet(modes_table, MODES_V1).select(["episode", "object", "mode"]).to_pylist()
        inputs[modes_table] = file_digest(modes_table)
        judged = {(r["episode"], r["object"]) for r in features.to_pylist()}
        extra = paths.enriched_dir / "modes.parquet"
        if extra.exists():
            rows = read_parquet(extra, MODES_V1).select(["episode", "object", "mode"]).to_pylist()
            inputs[extra] = file_digest(extra)
            table += rows
            judged |= {(r["episode"], r["object"]) for r in rows}
        modes = {(r["episode"], r["object"]): r["mode"] for r in table if (r["episode"], r["object"]) in judged}
        return modes, mode_names(list(modes.values())), "modes/modes.parquet", inputs
    modes = {(r["episode"], r["object"]): FALLBACK_CLASSES[0] if r["success"] else FALLBACK_CLASSES[1]
             for r in features.to_pylist()}
    return modes, list(FALLBACK_CLASSES), "features.parquet success (no modes/modes.parquet yet)", inputs

"""``outcome scores [--task TASK]``: every trained model's scores, family by family of the suite,
a table per task.

Reads the ``metrics.json`` that ``evaluate`` wrote for each task's model, variants and
ensembles under ``ROOT/models/``: the headline score (top-1 for a classifier, presence
accuracy for a segmenter) on the model's own validation set, on the second test set and on
every family of the robustness suite (``evaluate.shifts``), with the worst mode's recall
beside each, so a rare mode hidden behind a high top-1 shows.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rich.markup import escape
from rich.table import Table

from pipeline.errors import InputError

KEYS = {"classifier": "top1_accuracy", "segmenter": "presence_accuracy"}


def scored_models(root: Path, task: str | None = None) -> list[tuple[str, dict[str, Any]]]:
    """(model name, metrics) of every evaluated model under ``root/models``: a task's own model
    as the task's name, its variants and ensembles as ``task/name``."""
    models = root / "models"
    if task is not None and not (models / task).is_dir():
        raise InputError(f"{models / task}: no trained models of task {task!r} (dvc repro, or outcome run train)")
    found = []
    for metrics in sorted(models.glob("*/metrics.json")) + sorted(models.glob("*/*/*/metrics.json")):
        owner = metrics.relative_to(models).parts[0]
        if task is not None and owner != task:
            continue
        name = owner if metrics.parent.parent == models else f"{owner}/{metrics.parent.name}"
        found.append((name, json.loads(metrics.read_text())))
    if not found:
        raise InputError(f"{models}: no metrics.json of an evaluated model (dvc repro, or outcome run evaluate)")
    return found


def _cell(scores: dict[str, Any] | None, key: str) -> str:
    """``score (lowest recall of a mode) [flagged frames]``."""
    if not scores:
        return "-"
    recall = scores.get("recall") or {m: r["recall"] for m, r in scores.get("per_mode", {}).items() if r["support"]}
    worst = f" ({min(recall.values()):.2f})" if recall else ""
    flagged = escape(f" [{scores['flagged']}]") if scores.get("flagged") else ""
    return f"{scores[key]:.3f}{worst}{flagged}"


def scores_table(models: list[tuple[str, dict[str, Any]]], title: str = "") -> Table:
    """Rows: the model's own validation set, the second test set and each suite family; columns: the models."""
    families: list[str] = []
    for _, metrics in models:
        families += [f for f in metrics.get("shifts", {}) if f not in families]
    table = Table("test set", *(escape(f"{name}\n{m['model']}, {KEYS[m['kind']].replace('_accuracy', '')}") for name, m in models),
                  title=escape(title) or None, title_justify="left",
                  caption=escape("below the line: the robustness suite's families; score (lowest recall of any mode) "
                                 "[frames flagged, counted as misjudged]"),
                  caption_justify="left")
    table.columns[0].no_wrap = True
    rows = [("validation", lambda m: m["validation"])]
    if any("validation_nominal" in m for _, m in models):  # enrich's extra episodes left out
        rows.append(("validation, nominal", lambda m: m.get("validation_nominal")))
    rows.append(("second test set", lambda m: m.get("robust")))
    rows += [(f, lambda m, f=f: m.get("shifts", {}).get(f)) for f in families]
    for index, (label, pick) in enumerate(rows):
        table.add_row(label, *(_cell(pick(m), KEYS[m["kind"]]) for _, m in models), end_section=label == "second test set")
    return table


def per_mode_table(name: str, metrics: dict[str, Any]) -> Table:
    """One model's recall and precision per mode, with 95 % Wilson intervals and counts, on its
    validation set and the second test set (a segmenter's: over pixels)."""
    unit = "images" if metrics["kind"] == "classifier" else "pixels"
    table = Table("set", "mode", "recall [95 %]", unit, "precision [95 %]", "predicted",
                  title=escape(f"{name}: {metrics['model']}, per mode"), title_justify="left")
    for label, key in (("validation", "validation"), ("validation, nominal", "validation_nominal"), ("second test set", "robust")):
        scores = metrics.get(key)
        if not scores:
            continue
        per_mode = (scores if metrics["kind"] == "classifier" else scores["pixels"])["per_mode"]
        for mode, row in per_mode.items():
            if "recall_interval" not in row or not (row["support"] or row["predicted"]):
                continue
            (r_low, r_high), (p_low, p_high) = row["recall_interval"], row["precision_interval"]
            table.add_row(label, escape(mode), f"{row['recall']:.3f} [{r_low:.3f}, {r_high:.3f}]", str(row["support"]),
                          f"{row['precision']:.3f} [{p_low:.3f}, {p_high:.3f}]", str(row["predicted"]))
        table.add_section()
    return table


def scores_command(root: Path, task: str | None, as_json: bool, console, per_mode: bool = False) -> None:
    models = scored_models(root, task)
    if as_json:
        print(json.dumps({name: {"validation": m["validation"].get(KEYS[m["kind"]]),
                                 **{f: s[KEYS[m["kind"]]] for f, s in m.get("shifts", {}).items()}}
                          for name, m in models}))
        return
    by_task: dict[str, list[tuple[str, dict[str, Any]]]] = {}
    for name, metrics in models:  # a table per task: its models side by side stay readable in a terminal
        by_task.setdefault(metrics["task"], []).append((name.removeprefix(f"{metrics['task']}/"), metrics))
    for owner, task_models in by_task.items():
        console.print(scores_table(task_models, title=owner))
        if per_mode:
            for name, metrics in task_models:
                console.print(per_mode_table(f"{owner}/{name}" if name != owner else owner, metrics))

"""The labeller's commands ``outcome modes`` and ``outcome label`` (``outcome report``: :mod:`cli.report`)."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.table import Table
from rich.text import Text

from pipeline.paths import TaskPaths
from stages.modes.action_summary import read_summary
from stages.modes.catalogue import mode_keys, read_catalogue
from stages.modes.labels import UNLABELLED, check_labels, read_labels, set_label
from stages.tasks import TASKS


def _words(apart: list[dict]) -> str:
    return ", ".join(f"{a['feature']} {'+' if a['difference_sd'] > 0 else ''}{a['difference_sd']:.1f} sd" for a in apart)


def measured(summary: dict | None) -> dict[str, str]:
    """Mode key -> "best: P [low, high] of n; recommended: name" from an actions summary (none: {})."""
    if summary is None:
        return {}
    cells = {}
    for mode in summary["modes"]:
        figures = {f["primitive"]: f for f in mode["primitives"]}
        best = figures.get(mode["best"])
        if best is None:
            cells[mode["key"]] = "nothing judged"
            continue
        low, high = best["ci95"]
        cell = f"{best['primitive']} {best['p_success']:.0%} [{low:.0%}, {high:.0%}] of {best['judged']}"
        if mode["recommended"] != mode["best"]:
            chosen = figures[mode["recommended"]]
            cell += f"; cheapest near it: {chosen['primitive']} {chosen['p_success']:.0%}"
        cells[mode["key"]] = cell
    return cells


def modes_command(root: Path, task: str, console: Console) -> None:
    """Print the table of modes: key, size, share, what sets it apart, corrective action, and,
    when stage ``actions`` has run (``actions/summary.json``), the measured best primitive with its
    success rate and 95 % interval (and the cheapest primitive the stage recommends, when another)."""
    TASKS.get(task)
    paths = TaskPaths(root, task)
    catalogue = read_catalogue(paths.modes_dir / "modes.json")
    labels = read_labels(paths.labels)
    summary_path = paths.actions_dir / "summary.json"
    cells = measured(read_summary(summary_path) if summary_path.exists() else None)
    counts = catalogue["counts"]
    # Labels, mode keys and paths are printed as they are, never read as rich markup.
    columns = ["key", "size", "share", "sets it apart (vs other failures)", "corrective action"]
    if cells:
        columns.append("measured best (P(success) [95 %])")
    table = Table(*columns, title=Text(f"{task}: {counts['placements']} placements, {counts['failures']} failures"))
    total = max(counts["placements"], 1)

    def action(key: str) -> list[Text]:
        label = Text(labels[key]) if labels.get(key) else Text(UNLABELLED, style="bold red")
        return [label, Text(cells[key]) if key in cells else Text("not tried", style="dim")] if cells else [label]

    table.add_row("success", str(counts["success"]), f"{counts['success'] / total:.1%}", "the instructor's rule",
                  *action("success")[:1], *(["[dim]-[/]"] if cells else []))
    for mode in catalogue["modes"]:
        table.add_row(Text(str(mode["key"])), str(mode["size"]), f"{mode['size'] / total:.1%}",
                      Text(_words(mode["sets_apart"])), *action(mode["key"]))
    table.add_row("[dim]noise[/]", str(counts["noise"]), f"{counts['noise'] / total:.1%}", "[dim]outliers, not a mode[/]",
                  "[dim]-[/]", *(["[dim]-[/]"] if cells else []))
    console.print(table)
    orphans, _ = check_labels(labels, mode_keys(catalogue))
    if orphans:
        console.print(Text.assemble(("labels for modes that no longer exist:", "yellow"),
                                    f" {', '.join(orphans)} ({paths.labels})"))


def label_command(root: Path, task: str, key: str, action: str, console: Console) -> None:
    """Set a mode's corrective action in ``labels/<task>.yaml``."""
    TASKS.get(task)
    paths = TaskPaths(root, task)
    keys = mode_keys(read_catalogue(paths.modes_dir / "modes.json"))
    set_label(paths.labels, keys, key, action)
    console.print(Text(f"{paths.labels}: {key} -> {action.strip()}"))

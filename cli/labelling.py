"""The labeller's commands ``outcome modes`` and ``outcome label`` (``outcome report``: :mod:`cli.report`)."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.table import Table
from rich.text import Text

from cli.action_labels import by_mode, figures_of, not_tried, rate_line, summary_of, worse_warning
from cli.enrich_view import enriched_table
from pipeline.paths import TaskPaths
from stages.catalogue import load_project_params
from stages.modes.catalogue import mode_keys, read_catalogue
from stages.modes.labels import UNLABELLED, Label, check_labels, read_label_entries, set_label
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


def _action_text(label: Label | None) -> Text:
    if label is None:
        return Text(UNLABELLED, style="bold red")
    return Text.assemble(label.action, *([(f" ({label.primitive})", "cyan")] if label.primitive else []))


def _measured_table(summary: dict, labels: dict[str, Label]) -> Table:
    """Every tried primitive per mode with its rate, interval and cost, the label's choice marked."""
    table = Table("mode", "primitive", "P(success)", "95 % interval", "cost (s)", "judged", "",
                  title=Text("measured corrective actions (stage actions; 95 % Wilson intervals)"))
    for mode in summary["modes"]:
        chosen = labels[mode["key"]].primitive if mode["key"] in labels else None
        for i, figures in enumerate(mode["primitives"]):
            name = figures["primitive"]
            low, high = figures["ci95"]
            judged = bool(figures["judged"])
            marks = [word for word, hit in (("label", name == chosen), ("best", name == mode["best"]),
                                            ("recommended", name == mode["recommended"])) if hit]
            table.add_row(Text(mode["key"] if i == 0 else ""), Text(name),
                          f"{figures['p_success']:.1%}" if judged else "-", f"[{low:.1%}, {high:.1%}]" if judged else "-",
                          "-" if figures["mean_cost_s"] is None else f"{figures['mean_cost_s']:g}",
                          str(figures["judged"]), Text(", ".join(marks), style="bold" if "label" in marks else ""),
                          end_section=i == len(mode["primitives"]) - 1)
    return table


def label_warnings(summary: dict | None, labels: dict[str, Label], summary_path: Path) -> list[str]:
    """A line per label whose primitive is measurably worse than its mode's best, or was not tried."""
    modes = by_mode(summary)
    lines = []
    for key, label in labels.items():
        if label.primitive is None or key not in modes:
            continue
        if figures_of(modes[key], label.primitive) is None:
            lines.append(not_tried(key, label.primitive, summary_path))
        elif (line := worse_warning(key, label.primitive, modes[key])) is not None:
            lines.append(line)
    return lines


def modes_command(root: Path, task: str, console: Console) -> None:
    """Print the table of modes: key, size, share, what sets it apart, corrective action (and its
    primitive), and, when stage ``actions`` has run (``actions/summary.json``), the measured best
    primitive with its success rate and 95 % interval (and the cheapest primitive the stage
    recommends, when another); then every tried primitive per mode with its rate, interval and
    cost, the label's choice marked, and a warning per label whose primitive is measurably worse
    than the mode's best (its upper bound below the best's lower bound). When stage ``enrich`` has
    run, a second table gives every mode's nominal share and its share in the enriched set."""
    TASKS.get(task)
    paths = TaskPaths(root, task)
    catalogue = read_catalogue(paths.modes_dir / "modes.json")
    labels = read_label_entries(paths.labels)
    summary = summary_of(paths)
    cells = measured(summary)
    counts = catalogue["counts"]
    # Labels, mode keys and paths are printed as they are, never read as rich markup.
    columns = ["key", "size", "share", "sets it apart (vs other failures)", "corrective action"]
    if cells:
        columns.append("measured best (P(success) [95 %])")
    table = Table(*columns, title=Text(f"{task}: {counts['placements']} placements, {counts['failures']} failures"))
    total = max(counts["placements"], 1)

    def action(key: str) -> list[Text]:
        label = _action_text(labels.get(key))
        return [label, Text(cells[key]) if key in cells else Text("not tried", style="dim")] if cells else [label]

    table.add_row("success", str(counts["success"]), f"{counts['success'] / total:.1%}", "the instructor's rule",
                  *action("success")[:1], *(["[dim]-[/]"] if cells else []))
    for mode in catalogue["modes"]:
        table.add_row(Text(str(mode["key"])), str(mode["size"]), f"{mode['size'] / total:.1%}",
                      Text(_words(mode["sets_apart"])), *action(mode["key"]))
    table.add_row("[dim]noise[/]", str(counts["noise"]), f"{counts['noise'] / total:.1%}", "[dim]outliers, not a mode[/]",
                  "[dim]-[/]", *(["[dim]-[/]"] if cells else []))
    console.print(table)
    enriched = enriched_table(paths)
    if enriched is not None:
        console.print(enriched)
    if summary is not None and summary["modes"]:
        console.print(_measured_table(summary, labels))
    for line in label_warnings(summary, labels, paths.actions_dir / "summary.json"):
        console.print(Text.assemble(("warning:", "yellow"), f" {line}"), soft_wrap=True)
    orphans, _ = check_labels(labels, mode_keys(catalogue))
    if orphans:
        console.print(Text.assemble(("labels for modes that no longer exist:", "yellow"),
                                    f" {', '.join(orphans)} ({paths.labels})"))


def label_command(root: Path, task: str, key: str, action: str, console: Console, primitive: str | None = None) -> None:
    """Set a mode's corrective action in ``labels/<task>.yaml``, with ``primitive`` (checked against
    the registry and ``actions.candidates.<task>`` of ``root``'s params.yaml) as ``{action, primitive}``.
    When stage ``actions`` has run, print the primitive's measured rate and 95 % interval on the
    mode (or the mode's measured best, when no primitive is named), and a warning when it is
    measurably worse than the best."""
    TASKS.get(task)
    paths = TaskPaths(root, task)
    keys = mode_keys(read_catalogue(paths.modes_dir / "modes.json"))
    candidates: tuple[str, ...] = ()
    if primitive is not None:
        candidates = tuple(load_project_params(root / "params.yaml").actions.candidates.get(task, ()))
    set_label(paths.labels, keys, key, action, primitive, task, candidates)
    console.print(Text(f"{paths.labels}: {key} -> {action.strip()}" + (f" ({primitive})" if primitive else "")), soft_wrap=True)
    summary_path = paths.actions_dir / "summary.json"
    mode = by_mode(summary_of(paths)).get(key)
    if mode is None:
        return
    if primitive is None:
        best = figures_of(mode, mode["best"])
        if best is not None:
            console.print(Text(f"measured best on {key}: {rate_line(best)} (name it with --primitive {best['primitive']})"), soft_wrap=True)
        return
    figures = figures_of(mode, primitive)
    if figures is None:
        console.print(Text.assemble(("warning:", "yellow"), f" {not_tried(key, primitive, summary_path)}"), soft_wrap=True)
        return
    console.print(Text(f"measured on {key}: {rate_line(figures)}"), soft_wrap=True)
    warning = worse_warning(key, primitive, mode)
    if warning is not None:
        console.print(Text.assemble(("warning:", "yellow"), f" {warning}"), soft_wrap=True)

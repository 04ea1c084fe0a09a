"""``outcome report TASK``: one self-contained HTML page for labellers.

For every mode (success first, then the failure modes by size, then the noise): its
size and share, the features that set it apart, its current corrective action (or
UNLABELLED) and the primitive the label names, and pictures of example final scenes, the
judged object in orange. Once stage ``actions`` has run, each failure mode also shows
every tried primitive with its measured P(success), 95 % interval and cost, the label's
choice marked, and a warning where that choice is measurably worse than the mode's best
(:mod:`cli.action_labels`). Pictures are embedded as PNG data URIs, so the page is a
single file that opens anywhere.
"""

from __future__ import annotations

import html
from collections import defaultdict
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
from rich.console import Console
from rich.progress import Progress

from cli.action_labels import by_mode, figures_of, not_tried, summary_of, worse_warning
from cli.scene_pictures import ScenePainter, png_data_uri
from pipeline.artefacts import read_parquet
from pipeline.atomic import atomic_path
from pipeline.paths import TaskPaths
from schemas.modes import MODES_V1, NOISE, SUCCESS
from stages.catalogue import load_project_params
from stages.modes.catalogue import read_catalogue
from stages.modes.labels import UNLABELLED, Label, read_label_entries
from stages.tasks import TASKS

_CSS = """
body{font-family:system-ui,sans-serif;margin:24px;background:#fafafa;color:#222}
h1{margin-bottom:4px} .sub{color:#666;margin-top:0}
section{background:#fff;border:1px solid #ddd;border-radius:8px;padding:16px;margin:16px 0}
.key{font-family:monospace;font-size:1.2em;background:#eef;padding:2px 6px;border-radius:4px}
.action{font-weight:600} .unlabelled{color:#b00;font-weight:700}
.grid{display:grid;grid-template-columns:repeat(auto-fill,minmax(240px,1fr));gap:8px}
figure{margin:0} figure img{width:100%;border-radius:4px;border:1px solid #ccc}
figcaption{font-size:.8em;color:#555;font-family:monospace}
.primitive{font-family:monospace;color:#236} .warn{color:#a60;font-weight:600} tr.chosen td{font-weight:700}
table{border-collapse:collapse} td,th{padding:2px 10px;border-bottom:1px solid #eee;text-align:left}
"""


def _placements_by_mode(paths: TaskPaths, catalogue: dict, examples: int) -> dict[str, list[str]]:
    """Exemplars for the failure modes; the first placements for success and noise."""
    chosen: dict[str, list[str]] = {m["key"]: m["exemplars"][:examples] for m in catalogue["modes"]}
    table = read_parquet(paths.modes_dir / "modes.parquet", MODES_V1)
    for key in (SUCCESS, NOISE):
        rows = table.filter(pc.equal(table.column("mode"), key)).column("placement").to_pylist()
        chosen[key] = rows[:examples]
    return chosen


def _pictures(paths: TaskPaths, task_name: str, physics: Any, wanted: dict[str, list[str]], console) -> dict[str, str]:
    task = TASKS.get(task_name)
    episodes = read_parquet(paths.episodes_table, task.episode_schema)
    objects = read_parquet(paths.objects_table, task.object_schema)
    needed = sorted({int(p.split("/")[0][1:]) for ps in wanted.values() for p in ps})
    episode_rows = {r["episode"]: r for r in episodes.filter(pc.is_in(episodes.column("episode"), pa.array(needed, pa.int64()))).to_pylist()}
    object_rows: dict[int, list[dict]] = defaultdict(list)
    for row in objects.filter(pc.is_in(objects.column("episode"), pa.array(needed, pa.int64()))).to_pylist():
        object_rows[row["episode"]].append(row)
    painter = ScenePainter(task, physics)
    pictures = {}
    placements = [p for ps in wanted.values() for p in ps]
    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task("rendering scenes", total=len(placements))
        for placement in placements:
            episode, obj = (int(part[1:]) for part in placement.split("/"))
            pictures[placement] = png_data_uri(painter.render(episode_rows[episode], object_rows[episode], obj))
            progress.advance(bar)
    return pictures


def measured_html(key: str, mode: dict | None, label: Label | None, summary_path: Path) -> str:
    """The table of every primitive tried on mode ``key`` (rate, 95 % interval, cost; the label's
    choice, the best and the recommended marked) and a warning where the label's primitive is
    measurably worse than the best or was not tried; "" when the mode was not measured."""
    if mode is None:
        return ""
    chosen = label.primitive if label else None
    rows = []
    for figures in mode["primitives"]:
        name, (low, high) = figures["primitive"], figures["ci95"]
        judged = bool(figures["judged"])
        marks = [word for word, hit in (("label", name == chosen), ("best", name == mode["best"]),
                                        ("recommended", name == mode["recommended"])) if hit]
        cost = "-" if figures["mean_cost_s"] is None else f"{figures['mean_cost_s']:g}"
        rate = f"{figures['p_success']:.1%}" if judged else "-"
        interval = f"[{low:.1%}, {high:.1%}]" if judged else "-"
        row_class = ' class="chosen"' if name == chosen else ""
        rows.append(f'<tr{row_class}><td class="primitive">{html.escape(name)}</td><td>{rate}</td><td>{interval}</td>'
                    f"<td>{cost}</td><td>{figures['judged']}</td><td>{', '.join(marks)}</td></tr>")
    warning = None
    if chosen is not None:
        warning = (not_tried(key, chosen, summary_path) if figures_of(mode, chosen) is None
                   else worse_warning(key, chosen, mode))
    warn_html = f'<p class="warn">warning: {html.escape(warning)}</p>' if warning else ""
    return ("<table><tr><th>primitive</th><th>P(success)</th><th>95 % interval</th><th>cost (s)</th>"
            f"<th>judged trials</th><th></th></tr>{''.join(rows)}</table>{warn_html}")


def _section(title: str, key: str, size: int, share: str, apart: list[dict], label_entry: Label | None, figures: str,
             measured: str = "") -> str:
    if label_entry is None:
        label = f'<span class="unlabelled">{UNLABELLED}</span>'
    else:
        label = f'<span class="action">{html.escape(label_entry.action)}</span>'
        if label_entry.primitive:
            label += f' (primitive <span class="primitive">{html.escape(label_entry.primitive)}</span>)'
    rows = "".join(
        f"<tr><td>{html.escape(a['feature'])}</td><td>{'higher' if a['difference_sd'] > 0 else 'lower'}</td>"
        f"<td>{a['difference_sd']:+.2f} sd</td></tr>" for a in apart
    )
    apart_html = f"<table><tr><th>feature</th><th></th><th>vs other failures</th></tr>{rows}</table>" if rows else ""
    return (f'<section id="mode-{html.escape(key)}"><h2>{html.escape(title)} <span class="key">{html.escape(key)}</span></h2>'
            f"<p>{size} placements ({share}). Corrective action: {label}</p>{apart_html}{measured}"
            f'<div class="grid">{figures}</div></section>')


def build_report(root: Path, task: str, physics: Any, examples: int, console) -> str:
    """The HTML text of the labeller's report of ``task`` under ``root``."""
    paths = TaskPaths(root, task)
    catalogue = read_catalogue(paths.modes_dir / "modes.json")
    labels = read_label_entries(paths.labels)
    modes = by_mode(summary_of(paths))
    summary_path = paths.actions_dir / "summary.json"
    wanted = _placements_by_mode(paths, catalogue, examples)
    pictures = _pictures(paths, task, physics, wanted, console)
    counts = catalogue["counts"]

    def figures(key: str) -> str:
        return "".join(f'<figure><img alt="{html.escape(p)}" src="{pictures[p]}"><figcaption>{html.escape(p)}</figcaption></figure>'
                       for p in wanted.get(key, []))

    total = max(counts["placements"], 1)
    sections = [_section("Success", SUCCESS, counts["success"], f"{counts['success'] / total:.1%} of placements",
                         [], labels.get(SUCCESS), figures(SUCCESS))]
    for mode in catalogue["modes"]:
        sections.append(_section("Failure mode", mode["key"], mode["size"], f"{mode['share_of_failures']:.1%} of failures",
                                 mode["sets_apart"], labels.get(mode["key"]), figures(mode["key"]),
                                 measured_html(mode["key"], modes.get(mode["key"]), labels.get(mode["key"]), summary_path)))
    if counts["noise"]:
        sections.append(f'<section id="noise"><h2>Outliers <span class="key">{NOISE}</span></h2><p>{counts["noise"]} '
                        f'failures ({catalogue["noise_share_of_failures"]:.1%}) in low-density regions: no mode, no action.</p>'
                        f'<div class="grid">{figures(NOISE)}</div></section>')
    chosen = catalogue.get("chosen", {})
    header = (f"<h1>Outcome modes of {html.escape(task)}</h1><p class='sub'>{counts['placements']} placements, "
              f"{counts['failures']} failures, {len(catalogue['modes'])} failure modes. DBSCAN eps "
              f"{chosen.get('eps', float('nan')):.3f}, min_samples {chosen.get('min_samples', '-')}, "
              f"score {chosen.get('score', float('nan')):.3f} ({html.escape(catalogue['score'])}). "
              f"Set an action with <code>outcome label {html.escape(task)} MODE \"ACTION\"</code>.</p>")
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>outcome modes: {html.escape(task)}</title>"
            f"<style>{_CSS}</style></head><body>{header}{''.join(sections)}</body></html>")


def write_report(root: Path, task: str, physics: Any, out: Path, examples: int, console) -> Path:
    text = build_report(root, task, physics, examples, console)
    with atomic_path(out) as tmp:
        tmp.write_text(text)
    return out


def report_command(root: Path, task: str, out: Path | None, examples: int, console: Console) -> Path:
    """Write the labeller's HTML report; returns its path."""
    TASKS.get(task)
    params = load_project_params(root / "params.yaml")
    out = out or root / "reports" / f"{task}.html"
    write_report(root, task, params.simulate.physics, out, examples, console)
    console.print(f"report written to {out}", markup=False)
    return out

"""``outcome modes``' view of stage ``enrich``: every mode's nominal share beside its share in
the enriched set, the nominal share read back from the extra episodes, and its images."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text

from pipeline.paths import TaskPaths
from stages.modes.enrich_summary import read_summary


def _interval(row: dict, share: str, interval: str) -> str:
    low, high = row[interval]
    return f"{row[share]:.2%} [{low:.2%}, {high:.2%}]"


def enriched_table(paths: TaskPaths) -> Table | None:
    """The table of ``enriched/summary.json``, or None before stage ``enrich`` has run."""
    summary = read_summary(paths.enriched_dir / "summary.json")
    if summary is None:
        return None
    minimum = summary["minimum"]
    title = (f"enriched: {summary['extra_episodes']} extra episodes ({summary['extra_placements']} placements) beside "
             f"{summary['nominal_placements']} nominal placements; minimum {minimum['train']} training, "
             f"{minimum['validation']} validation images per mode")
    table = Table("key", "nominal share [95 %]", "share enriched", "nominal share reweighted from the extra [95 %]",
                  "training", "validation", "extra", title=Text(title))
    for key, row in summary["modes"].items():
        reweighted = _interval(row, "reweighted_share", "reweighted_interval") if "reweighted_share" in row else "-"
        if "agrees" in row and not row["agrees"]:
            reweighted += " (disagrees)"
        train = f"{row['train']}{' (short)' if row['train'] < minimum['train'] else ''}"
        validation = f"{row['validation']}{' (short)' if row['validation'] < minimum['validation'] else ''}"
        table.add_row(Text(key), _interval(row, "nominal_share", "nominal_interval"), f"{row['enriched_share']:.2%}",
                      Text(reweighted), train, validation, str(row["extra"]))
    return table

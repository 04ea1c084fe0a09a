"""``outcome list``: the stages, tasks and models, each with the module that defines it."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table
from rich.text import Text

from stages.catalogue import SPECS
from stages.models.zoo import MODELS
from stages.tasks import TASKS


def list_command(console: Console) -> None:
    """The stages (pipeline order), tasks and models, each with the module that defines it."""
    table = Table("kind", "name", "module", "what")
    for spec in SPECS:
        table.add_row("stage", spec.name, spec.module, Text(spec.help))
    for name in TASKS:
        task = TASKS.get(name)
        table.add_row("task", name, task.simulate_episode.__module__, Text(f"{task.kind}: {task.doc}"))
    for name in MODELS:
        entry = MODELS.get(name)
        table.add_row("model", name, entry.builder.__module__, Text(f"{entry.kind}: {entry.doc}"))
    console.print(table)

"""Stages: named steps from input artefacts and params to output artefacts.

A stage is a plain function ``run(ctx) -> summary`` registered in :data:`STAGES`. The
framework resolves the parameters, the project root, the task and the runner options
into a :class:`StageContext`; the stage reads only its inputs and writes only its
outputs, through :mod:`pipeline.artefacts`. The summary (counts, shares, where things
went) is printed by the CLI.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console

from pipeline.paths import TaskPaths
from pipeline.registry import Registry
from pipeline.runner import RunnerOptions


@dataclass(frozen=True)
class StageContext:
    """What a stage run gets: resolved params, the task, the root and how to run shards."""

    stage: str
    params: Any
    root: Path
    task: str | None = None
    runner: RunnerOptions = field(default_factory=RunnerOptions)
    console: Console = field(default_factory=lambda: Console(stderr=True))
    variant: str | None = None  # a model variant (``train.variants``), for the stages that train and score one

    @property
    def paths(self) -> TaskPaths:
        if self.task is None:
            raise ValueError(f"stage {self.stage!r} needs a task")
        return TaskPaths(self.root, self.task)


@dataclass(frozen=True)
class Stage:
    """A registered stage: its name, one-line help, function, whether it needs ``--task``
    and whether it takes ``--variant``."""

    name: str
    help: str
    run: Callable[[StageContext], dict[str, Any]]
    needs_task: bool = True
    takes_variant: bool = False


STAGES: Registry[Stage] = Registry("stage")

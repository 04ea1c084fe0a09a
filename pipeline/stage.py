"""Stages: named steps from input artefacts and params to output artefacts, declared in one place.

A stage is a plain function ``run(ctx) -> summary``. Its :class:`StageSpec` says everything
else about it: its name and help, where its function lives (imported only when the stage
runs, so declaring a stage costs nothing), the params section it owns, and the
:class:`DvcStage` entries of ``dvc.yaml`` it makes: over which tasks or models it runs,
the params keys it reads, the data it reads and the outputs it writes. ``dvc.yaml`` is
generated from these declarations (``outcome dvc-yaml``), with the code each stage imports
as its code deps. ``outcome run`` gives a stage a :class:`pipeline.params.ParamsView` of the
keys its ``dvc.yaml`` stage tracks, so it cannot read a key that DVC does not watch for it.

The framework resolves the parameters, the project root, the task and the runner options
into a :class:`StageContext`; the stage reads only its inputs and writes only its
outputs, through :mod:`pipeline.artefacts`. The summary (counts, shares, where things
went) is printed by the CLI.

Templates: a path or params key may hold ``{task}`` (the task the stage runs on) and
``{variant}`` (the model variant or ensemble it trains or scores).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from rich.console import Console

from pipeline.params import Section
from pipeline.paths import TaskPaths
from pipeline.registry import Registry
from pipeline.runner import RunnerOptions

# What a DVC stage runs over: every task of a kind, every model variant or ensemble of
# ``train.variants`` / ``train.ensembles`` (with ``{task}`` the model's task), or one task.
Over = Literal["placement", "variants", "ensembles"]


@dataclass(frozen=True)
class StageContext:
    """What a stage run gets: resolved params, the task, the root and how to run shards."""

    stage: str
    params: Any
    root: Path
    task: str | None = None
    runner: RunnerOptions = field(default_factory=RunnerOptions)
    console: Console = field(default_factory=lambda: Console(stderr=True))
    variant: str | None = None  # a model variant (``train.variants``) or ensemble, for the stages that train and score one
    ensemble: bool = False  # ``variant`` names an ensemble (``train.ensembles``), not a variant

    @property
    def paths(self) -> TaskPaths:
        if self.task is None:
            raise ValueError(f"stage {self.stage!r} needs a task")
        return TaskPaths(self.root, self.task)

    @property
    def task_params(self) -> Any:
        """The ``tasks.<task>`` block of the params (the CLI has checked the task's name)."""
        if self.task is None:
            raise ValueError(f"stage {self.stage!r} needs a task")
        return getattr(self.params.tasks, self.task)


@dataclass(frozen=True)
class Output:
    """A file or folder a DVC stage writes, and how DVC treats it.

    Attributes:
        path: template of the path under the project root, e.g. ``datasets/{task}/episodes``.
        kind: ``outs`` (cached data), ``metrics`` (DVC metrics) or ``plots`` (DVC plots).
        cache: whether DVC caches it (``False``: a small file kept in place, e.g. a metrics file).
        persist: whether DVC leaves the previous version in place while the stage runs.
        plot: the DVC plot options of a plot (``x``, ``y``, ``template``, ...).
        note: a comment written above it in ``dvc.yaml``.
    """

    path: str
    kind: Literal["outs", "metrics", "plots"] = "outs"
    cache: bool = True
    persist: bool = False
    plot: Mapping[str, Any] = field(default_factory=dict)
    note: str = ""

    def options(self) -> dict[str, Any]:
        """The DVC options of the entry (empty: a plain path)."""
        options: dict[str, Any] = dict(self.plot)
        if self.persist:
            options["persist"] = True
        if not self.cache:
            options["cache"] = False
        return options


@dataclass(frozen=True)
class DvcStage:
    """One stage of ``dvc.yaml`` that runs a :class:`StageSpec`.

    Attributes:
        over: a ``foreach`` over every task of a kind (``placement``), every entry of
            ``train.variants`` or of ``train.ensembles``.
        task: the one task it runs on when it runs on one (no ``foreach``); neither
            ``over`` nor ``task``: a stage that takes no task.
        name: its name in ``dvc.yaml`` (default: the stage's name).
        params: the params keys it reads (templates); DVC reruns it when one changes.
        deps: the data and asset files or folders it reads (templates); its code deps are
            found from the imports of the stage's module.
        outs: what it writes.
        top_plots: plots of files inside its outs, listed in ``dvc.yaml``'s top-level
            ``plots`` (a stage's own plots may not lie inside its outs).
        note: a comment written above it in ``dvc.yaml``.
    """

    over: Over | None = None
    task: str | None = None
    name: str | None = None
    params: tuple[str, ...] = ()
    deps: tuple[str, ...] = ()
    outs: tuple[Output, ...] = ()
    top_plots: tuple[Output, ...] = ()
    note: str = ""

    def __post_init__(self) -> None:
        if self.over is not None and self.task is not None:
            raise ValueError("a DvcStage runs either over a kind of items (over=...) or on one task (task=...)")

    @property
    def takes_variant(self) -> bool:
        return self.over in ("variants", "ensembles")

    def declared_params(self, task: str | None, variant: str | None) -> tuple[str, ...]:
        """Its params keys with ``{task}`` and ``{variant}`` filled in."""
        return tuple(key.format(task=task, variant=variant) for key in self.params)


@dataclass(frozen=True)
class StageSpec:
    """A stage's declaration: everything the CLI, the params model and ``dvc.yaml`` need.

    Attributes:
        name: what ``outcome run NAME`` takes.
        help: one line for ``outcome list``.
        entry: ``"package.module:function"``, the stage's ``run(ctx) -> summary``.
        section: the ``params.yaml`` section the stage owns and its model (a stage may
            read other stages' sections too, as its ``DvcStage.params`` say).
        dvc: its stages in ``dvc.yaml`` (none: a stage run by hand only).
        needs_task: whether it takes ``--task``.
    """

    name: str
    help: str
    entry: str
    section: tuple[str, type[Section]] | None = None
    dvc: tuple[DvcStage, ...] = ()
    needs_task: bool = True

    @property
    def module(self) -> str:
        return self.entry.partition(":")[0]

    @property
    def takes_variant(self) -> bool:
        """Whether it takes ``--variant`` (a DVC stage of it runs over variants or ensembles)."""
        return any(d.takes_variant for d in self.dvc)

    def dvc_stage_for(self, task: str | None, kind: str | None, source: str | None) -> DvcStage | None:
        """The DVC stage that a run on ``task`` (of ``kind``) makes, with ``source`` the entry of
        ``train`` that ``--variant`` names (``variants`` or ``ensembles``, None without one)."""
        for dvc in self.dvc:
            if source is not None:
                if dvc.over == source:
                    return dvc
            elif not dvc.takes_variant and (dvc.task == task if dvc.task else dvc.over == kind):
                return dvc
        return None

    def load(self) -> Callable[[StageContext], dict[str, Any]]:
        """The stage's function (its module is imported here, when the stage runs)."""
        module, _, function = self.entry.partition(":")
        return getattr(importlib.import_module(module), function)


def catalogue(specs: tuple[StageSpec, ...] | list[StageSpec]) -> Registry[StageSpec]:
    """A registry of ``specs`` by name; two stages of one name, or two owners of one
    params section, are an error."""
    registry: Registry[StageSpec] = Registry("stage")
    owners: dict[str, str] = {}
    for spec in specs:
        registry.add(spec.name, spec)
        if spec.section is not None:
            section = spec.section[0]
            if section in owners:
                raise ValueError(f"params section {section!r} is owned by stages {owners[section]!r} and {spec.name!r}")
            owners[section] = spec.name
    return registry

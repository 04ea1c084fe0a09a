"""``outcome run``: one stage outside DVC, with the checks ``dvc repro`` relies on."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from pipeline.clusters import check_cluster
from pipeline.code_deps import PROJECT_PACKAGES
from pipeline.errors import FactoryError
from pipeline.locks import output_locks
from pipeline.params import ParamsView
from pipeline.paths import find_root
from pipeline.runner import RunnerOptions
from pipeline.stage import DvcStage, StageContext, StageSpec
from stages.catalogue import STAGES, load_project_params, task_params, tasks_of_kind
from stages.tasks import TASKS


def runs_on(spec: StageSpec) -> list[str]:
    """The tasks ``spec`` runs on, from its ``dvc.yaml`` stages (every task if it declares none)."""
    if not spec.dvc:
        return list(TASKS)
    tasks: list[str] = []
    for dvc in spec.dvc:
        if dvc.task is not None:
            tasks.append(dvc.task)
        elif dvc.over is not None:
            tasks += tasks_of_kind("placement")
    return sorted(set(tasks))


def check_task(spec: StageSpec, task: str | None) -> None:
    """Fail before any work when ``spec`` needs a task it was not given, or does not run on it."""
    if not spec.needs_task:
        if task:
            raise FactoryError(f"stage {spec.name!r} takes no --task")
        return
    if not task:
        raise FactoryError(f"stage {spec.name!r} needs --task TASK (see 'outcome list')")
    TASKS.get(task)  # an unknown task: the closest names
    allowed = runs_on(spec)
    if task not in allowed:
        raise FactoryError(f"stage {spec.name!r} does not run on task {task!r} (a {TASKS.get(task).kind} task); "
                           f"it runs on {', '.join(allowed)}")


def variant_source(spec: StageSpec, params: Any, variant: str | None, task: str | None) -> str | None:
    """Where ``--variant`` is defined for ``spec`` (``variants`` or ``ensembles`` of ``train``),
    checked against the stage and the task before any work; None without ``--variant``."""
    sources = [d.over for d in spec.dvc if d.takes_variant]
    if variant is None:
        if sources and not spec.dvc_stage_for(task, TASKS.get(task).kind if task else None, None):
            what = "an ensemble" if sources[0] == "ensembles" else "a model variant"
            raise FactoryError(f"stage {spec.name!r} needs --variant NAME, {what} of train.{sources[0]} "
                               f"(defined: {', '.join(getattr(params.train, sources[0])) or 'none'})")
        return None
    if not sources:
        raise FactoryError(f"stage {spec.name!r} takes no --variant (train, evaluate and ensemble do)")
    for source in sources:
        entry = getattr(params.train, source).get(variant)
        if entry is not None:
            if entry.task != task:
                what = "a model" if source == "variants" else "an ensemble"
                raise FactoryError(f"--variant {variant!r} is {what} of task {entry.task!r}, not {task!r}")
            return source
    known = ", ".join(sorted(n for source in sources for n in getattr(params.train, source))) or "none"
    where = " or ".join(f"train.{source}" for source in sources)
    hint = ""
    if "ensembles" not in sources and variant in params.train.ensembles:
        hint = f"; {variant!r} is an ensemble: outcome run ensemble --variant {variant}"
    raise FactoryError(f"--variant {variant!r}: not in {where} (defined: {known}){hint}")


def run_stage(args: argparse.Namespace, console: Console) -> None:
    spec = STAGES.get(args.stage)
    root = (args.root or find_root()).resolve()
    check_task(spec, args.task)
    if args.variant and not spec.takes_variant:
        raise FactoryError(f"stage {spec.name!r} takes no --variant (train, evaluate and ensemble do)")
    params = load_project_params(args.params or root / "params.yaml", args.overrides)
    if args.task:
        task_params(params, args.task)
    source = variant_source(spec, params, args.variant, args.task)
    folders = TASKS.get(args.task).shipped_folders(task_params(params, args.task)) if args.task else ()
    runner = RunnerOptions(workers=args.workers, scheduler=args.scheduler, no_workers_timeout_s=args.no_workers_timeout,
                           folders=folders, cluster=args.cluster)
    # A bad --workers, scheduler address, --cluster or --no-workers-timeout fails here, before any work.
    runner.resolved_workers()
    check_cluster(args.cluster, runner.resolved_scheduler(), args.workers)
    runner.resolved_no_workers_timeout()
    dvc = spec.dvc_stage_for(args.task, TASKS.get(args.task).kind if args.task else None, source)
    # The stage sees the params keys its dvc.yaml stage tracks, and no others (a stage that
    # DVC does not run sees them all).
    if dvc is not None:
        params = ParamsView(params, dvc.declared_params(args.task, args.variant), owner=f"stage {spec.name!r}")
    ctx = StageContext(spec.name, params, root, args.task, runner, console, args.variant, source == "ensembles")
    loaded = set(sys.modules)
    run = spec.load()
    started = time.perf_counter()
    with output_locks(declared_outputs(dvc, root, args.task, args.variant)):
        summary = run(ctx)
    log_imports(spec.name, args.task, args.variant, set(sys.modules) - loaded)
    title = spec.name + (f" {args.task}" if args.task else "") + (f" (variant {args.variant})" if args.variant else "")
    # Summary values come from the stage (paths, names from params): printed as they are, not as markup.
    table = Table(title=Text(title), show_header=False)
    for key, value in summary.items():
        table.add_row(Text(str(key)), Text(str(value)))
    table.add_row("wall time", f"{time.perf_counter() - started:.1f} s")
    console.print(table)


def declared_outputs(dvc: DvcStage | None, root: Path, task: str | None, variant: str | None) -> list[Path]:
    """The files and folders the DVC stage ``dvc`` writes, under ``root`` (none without one)."""
    if dvc is None:
        return []
    return [root / out.path.format(task=task, variant=variant) for out in dvc.outs]


IMPORTS_LOG_ENV = "OUTCOME_IMPORTS_LOG"


def log_imports(stage: str, task: str | None, variant: str | None, modules: set[str]) -> None:
    """With ``$OUTCOME_IMPORTS_LOG`` set, append one JSON line naming the project source files
    the stage imported while it ran (the tests check each is among its ``dvc.yaml`` deps: an
    import that reading the source cannot see would show here)."""
    log = os.environ.get(IMPORTS_LOG_ENV)
    if not log:
        return
    files = sorted(str(Path(sys.modules[m].__file__).resolve()) for m in modules
                   if m.split(".")[0] in PROJECT_PACKAGES and getattr(sys.modules.get(m), "__file__", None))
    with open(log, "a") as handle:
        handle.write(json.dumps({"stage": stage, "task": task, "variant": variant, "files": files}) + "\n")

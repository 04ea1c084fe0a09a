"""The stage catalogue: every stage of the pipeline as its family declares it, and the params model.

Each stage family (:mod:`stages.placement`, :mod:`stages.modes`, :mod:`stages.imaging`,
:mod:`stages.learning`, :mod:`stages.piles`, :mod:`stages.bandit`) declares its stages in
its ``STAGES`` (:class:`pipeline.stage.StageSpec`): name, function, params section, and the
``dvc.yaml`` stages it makes. This module gathers them, in pipeline order; nothing
registers itself by being imported. The params model of ``params.yaml`` is made of the
sections the stages own plus one block per registered task (:data:`stages.tasks.TASKS`).

A new stage: declare it in its family's ``STAGES`` (a new family: add it to
:data:`FAMILIES`), then ``outcome dvc-yaml --write``.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

from pydantic import Field, create_model, model_validator

from pipeline.params import Section, load
from pipeline.registry import Registry
from pipeline.stage import StageSpec, catalogue
from stages import bandit, imaging, learning, modes, piles, placement
from stages.tasks import TASKS

FAMILIES = (placement, modes, imaging, learning, piles, bandit)
SPECS: tuple[StageSpec, ...] = tuple(spec for family in FAMILIES for spec in family.STAGES)  # in pipeline order
STAGES: Registry[StageSpec] = catalogue(SPECS)


def deep_merge(defaults: dict[str, Any], given: dict[str, Any]) -> dict[str, Any]:
    """``given`` over ``defaults``, block by block: a task variant's defaults fill what the file leaves out."""
    merged = dict(defaults)
    for key, value in given.items():
        base = merged.get(key)
        merged[key] = deep_merge(base, value) if isinstance(base, dict) and isinstance(value, dict) else value
    return merged


def tasks_of_kind(kind: str) -> list[str]:
    """The registered tasks of ``kind`` (``placement`` or ``pile``), sorted."""
    return [name for name in TASKS if TASKS.get(name).kind == kind]


class _TasksBase(Section):
    @model_validator(mode="before")
    @classmethod
    def _variant_defaults(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        merged = dict(data)
        for name in TASKS:
            given = data.get(name, {})
            if isinstance(given, dict):
                merged[name] = deep_merge(TASKS.get(name).defaults, given)
        return merged


@cache
def project_params_model() -> type[Section]:
    """The root model of ``params.yaml``: every stage's section, and a block per task."""
    sections = dict(sorted(spec.section for spec in SPECS if spec.section is not None))
    tasks_model = create_model(
        "TasksParams",
        __base__=_TasksBase,
        **{name: (TASKS.get(name).params_model, Field(default_factory=TASKS.get(name).default_params)) for name in TASKS},
    )
    return create_model(
        "ProjectParams",
        __base__=Section,
        **{name: (model, Field(default_factory=model)) for name, model in sections.items()},
        tasks=(tasks_model, Field(default_factory=tasks_model)),
    )


def load_project_params(path: Path, overrides: list[str] | tuple[str, ...] = ()) -> Any:
    """Validated ``params.yaml`` (with ``--set`` overrides); errors name the key and range."""
    return load(project_params_model(), path, overrides)


def task_params(params: Any, task: str) -> Section:
    """The ``tasks.<task>`` block (the task name is checked against the registry)."""
    TASKS.get(task)
    return getattr(params.tasks, task)

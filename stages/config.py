"""The project's parameters: the sections of ``params.yaml``, one per stage, plus ``tasks``.

Each stage module registers its section with :data:`SECTIONS` (``SECTIONS.add("modes",
ModesParams)``), so adding a stage never edits this file. ``tasks`` has one block per
registered task (see :mod:`stages.tasks`); a variant task's own defaults (for example
``n_objects: [1, 1]``) sit under whatever the file sets.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

from pydantic import Field, create_model, model_validator

from pipeline.params import Section, load
from pipeline.registry import Registry
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams


SECTIONS: Registry[type[Section]] = Registry("params section")


class SimulateParams(Section):
    """``simulate``: seeding, sharding and physics shared by every task."""

    seed: int = Field(0, ge=0, le=2**63 - 1, description="global seed; episodes draw from (seed, task, index)")
    shard_episodes: int = Field(250, ge=1, le=1_000_000, description="episodes per shard (one MCAP file each)")
    max_failure_share: float = Field(
        0.05, ge=0.0, le=1.0, description="fail the stage when more episodes than this share end not 'ok'"
    )
    physics: PhysicsParams = PhysicsParams()

    def content_fields(self) -> dict[str, Any]:
        """What shapes the data: everything but the shard size, which changes no byte of the tables."""
        return self.model_dump(mode="json", exclude={"shard_episodes"})


class FeaturesParams(Section):
    """``features``: the instructor's success rule."""

    bounds_tolerance_m: float = Field(
        2e-3, ge=0.0, le=0.05, description="slack of the 'inside the container' test (soft contacts)"
    )


SECTIONS.add("simulate", SimulateParams)
SECTIONS.add("features", FeaturesParams)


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
                merged[name] = {**TASKS.get(name).defaults, **given}
        return merged


@cache
def project_params_model() -> type[Section]:
    """The root model of ``params.yaml``: every registered section, and a block per task."""
    from stages import load_stages

    load_stages()
    tasks_model = create_model(
        "TasksParams",
        __base__=_TasksBase,
        **{name: (TASKS.get(name).params_model, Field(default_factory=TASKS.get(name).default_params)) for name in TASKS},
    )
    return create_model(
        "ProjectParams",
        __base__=Section,
        **{name: (SECTIONS.get(name), Field(default_factory=SECTIONS.get(name))) for name in SECTIONS},
        tasks=(tasks_model, Field(default_factory=tasks_model)),
    )


def load_project_params(path: Path, overrides: list[str] | tuple[str, ...] = ()) -> Any:
    """Validated ``params.yaml`` (with ``--set`` overrides); errors name the key and range."""
    return load(project_params_model(), path, overrides)


def task_params(params: Any, task: str) -> Section:
    """The ``tasks.<task>`` block (the task name is checked against the registry)."""
    TASKS.get(task)
    return getattr(params.tasks, task)

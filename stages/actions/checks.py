"""The primitives' parameters and a task's candidates, checked before any trial runs.

``actions.primitives.<name>`` in ``params.yaml`` holds overrides of a primitive's own
parameter model (its defaults fill what the file leaves out); ``actions.candidates.<task>``
names the primitives a task tries. Both are checked here, against the registry, so that a
bad value stops the stage with one :class:`pipeline.errors.ConfigError` naming the key.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import ValidationError

from pipeline.errors import ConfigError
from pipeline.registry import did_you_mean
from stages.actions.base import PRIMITIVES, ActionParams
from stages.tasks.base import Task


def primitive_params(overrides: Mapping[str, Mapping[str, Any]], key: str = "actions.primitives") -> dict[str, ActionParams]:
    """Every registered primitive's parameters, ``overrides[name]`` over its defaults."""
    unknown = sorted(set(overrides) - set(PRIMITIVES.names()))
    if unknown:
        raise ConfigError(f"params.yaml: {key}.{unknown[0]}: unknown primitive.{did_you_mean(unknown[0], PRIMITIVES.names())} "
                          f"Known primitives: {', '.join(PRIMITIVES.names())}")
    resolved, problems = {}, []
    for name in PRIMITIVES.names():
        given = overrides.get(name) or {}
        try:
            resolved[name] = PRIMITIVES.get(name).params_model.model_validate(dict(given))
        except ValidationError as error:
            for item in error.errors():
                where = ".".join(map(str, (key, name, *item["loc"])))
                if item["type"] == "extra_forbidden":
                    known = ", ".join(PRIMITIVES.get(name).params_model.model_fields)
                    problems.append(f"  {where}: unknown key. Allowed keys here: {known}.")
                else:
                    problems.append(f"  {where} = {item.get('input')!r}: {item['msg']}")
    if problems:
        raise ConfigError("params.yaml: invalid parameter" + ("s" if len(problems) > 1 else "") + ":\n" + "\n".join(problems))
    return resolved


def check_candidates(task: Task, names: Sequence[str], key: str) -> None:
    """That ``task`` can try each of ``names``: registered, listed once, with what each needs."""
    for name in names:
        if name not in PRIMITIVES:
            raise ConfigError(f"params.yaml: {key}: unknown primitive {name!r}.{did_you_mean(name, PRIMITIVES.names())} "
                              f"Known primitives: {', '.join(PRIMITIVES.names())}")
    if len(set(names)) != len(names):
        raise ConfigError(f"params.yaml: {key} = {list(names)}: a primitive is listed twice")
    if names and task.rest_rows is None:
        raise ConfigError(f"params.yaml: {key}: task {task.name} has no rest_rows to tabulate what an action leaves, "
                          "so it can list no primitive")
    for name in names:
        primitive = PRIMITIVES.get(name)
        if primitive.pusher and task.final_spec is None:
            raise ConfigError(f"params.yaml: {key}: {name} needs a pusher in the task's scene, and {task.name} has no "
                              "final_spec to add it to")
        missing = primitive.missing(task)
        if missing:
            raise ConfigError(f"params.yaml: {key}: {name} needs {missing[0]}, which the task does not have")

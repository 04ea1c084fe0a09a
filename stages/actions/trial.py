"""One trial: a primitive acts on an episode's final scene and the task judges what it leaves.

The judgement is the task's own: its ``extract_features`` (the instructor's success rule
and the outcome features, :class:`stages.tasks.base.Task`) over the episode's row and its
object rows as the scene now is (:func:`stages.actions.scene.state_rows`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from stages.actions.base import ActionParams, Primitive
from stages.actions.scene import action_scene, state_rows
from stages.tasks.base import Task
from stages.tasks.physics import PhysicsParams


@dataclass(frozen=True)
class TrialResult:
    """A trial's outcome.

    Attributes:
        status: the settle status (``ok``; otherwise the trial is not judged).
        success: the task's success rule on the judged object (None unless ``ok``).
        features: the judged object's feature row after the action (None unless ``ok``).
        sampled: what the primitive drew (name with unit -> value).
        objects: every object row after the action (``final_*`` poses, contacts).
    """

    status: str
    success: bool | None
    features: dict[str, Any] | None
    sampled: dict[str, float]
    objects: list[dict]


def judge(task: Task, episode: dict, objects: list[dict], judged: int, bounds_tolerance_m: float) -> dict[str, Any]:
    """The judged object's feature row by the task's own extractor (``success`` among its columns)."""
    episodes = pa.Table.from_pylist([episode]).select(task.episode_schema.column_names()).cast(task.episode_schema.arrow())
    table = pa.Table.from_pylist(objects).select(task.object_schema.column_names()).cast(task.object_schema.arrow())
    features = task.extract_features(episodes, table, bounds_tolerance_m).to_pylist()
    return next(row for row in features if row["object"] == objects[judged]["object"])


def run_trial(task: Task, task_params: Any, physics: PhysicsParams, episode: dict, objects: list[dict], judged: int,
              primitive: Primitive, params: ActionParams, rng: np.random.Generator,
              bounds_tolerance_m: float) -> TrialResult:
    """Act with ``primitive`` on object ``judged`` of ``episode`` (its rows as ``simulate`` wrote them).

    Args:
        episode: the episode's row (status ``ok``); objects: its object rows, in object order.
        rng: the trial's generator; every random value the primitive draws comes from it.
        bounds_tolerance_m: the success rule's slack (``features.bounds_tolerance_m``).
    """
    scene = action_scene(task, task_params, physics, episode, objects, judged, pusher=primitive.pusher)
    outcome = primitive.act(scene, params, rng)
    if outcome.status != "ok":
        return TrialResult(outcome.status, None, None, outcome.sampled, [])
    rows = state_rows(scene)
    features = judge(task, {**episode, "status": "ok"}, rows, judged, bounds_tolerance_m)
    return TrialResult("ok", bool(features["success"]), features, outcome.sampled, rows)

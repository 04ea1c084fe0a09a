"""The corrective-action primitive interface and registry.

A primitive acts on one episode's final scene, rebuilt in MuJoCo from its table rows by the
task's own ``final_scene`` (:class:`stages.tasks.base.Task`), on one judged object: it
moves things (a kinematic pusher, a regrasp), then lets everything rest with the settle
loop the tasks use (:func:`stages.tasks.physics.settle`). What it leaves is judged by the
task's own feature extractor and success rule (:mod:`stages.actions.trial`), never by a
copy of them. Primitives are registered by name with :data:`PRIMITIVES`; each has a
parameter model (a section of ``actions.primitives`` in ``params.yaml``) whose
``cost_s`` is the action's effort figure.

Frames and units: world frame, metres, seconds, radians; the container frame is the
task's (origin at the container's centre on the ground, yaw about world z).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from pydantic import Field

from pipeline.params import Section
from pipeline.registry import Registry
from stages.tasks.base import Task
from stages.tasks.physics import PhysicsParams, settle


class ActionParams(Section):
    """Base of every primitive's parameters: its effort figure."""

    cost_s: float = Field(0.0, ge=0.0, le=3600.0,
                          description="effort of the action: the arm's planning and motion time (s)")


@dataclass
class ActionScene:
    """One episode's final scene, ready for a primitive to act on.

    Attributes:
        task, task_params: the registered task and its ``tasks.<task>`` block.
        physics: the simulate stage's physics (timestep, rest rule, friction).
        model, data: the scene at rest (``task.final_scene``), with a mocap body
            ``pusher`` (far below the ground, touching only the objects) when the
            primitive asked for one.
        episode, objects: the episode's row and its object rows (object order).
        judged: index of the object the action is for (body ``o<judged>``).
        body_ids: MuJoCo body ids of every object, in object order.
        pusher: mocap index of the pusher (``data.mocap_pos[pusher]``), or None.
    """

    task: Task
    task_params: Any
    physics: PhysicsParams
    model: mujoco.MjModel
    data: mujoco.MjData
    episode: dict
    objects: list[dict]
    judged: int
    body_ids: list[int]
    pusher: int | None = None

    @property
    def container_centre_m(self) -> np.ndarray:
        """(x, y) of the container's centre, world frame (m)."""
        return np.array([self.episode["container_x_m"], self.episode["container_y_m"]], dtype=float)

    @property
    def rim_z_m(self) -> float:
        """World z of the container's rim (m)."""
        return float(self.episode["container_floor_z_m"] + self.episode["container_height_m"])

    @property
    def judged_body(self) -> int:
        return self.body_ids[self.judged]

    def settle(self, min_time_s: float = 0.0) -> str:
        """Step until every object rests (the tasks' settle loop); its status (``ok``, ``timeout``,
        ``diverged``, ``left_world``). ``min_time_s`` is counted from now, not from time 0."""
        return settle(self.model, self.data, self.body_ids, self.physics, min_time_s=self.data.time + min_time_s).status


@dataclass(frozen=True)
class ActionOutcome:
    """What a primitive reports: the settle status it ended with and the values it sampled
    (name with its unit -> value, e.g. ``distance_m``), recorded with the trial."""

    status: str
    sampled: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Primitive:
    """A registered corrective action.

    Attributes:
        name: registry name, e.g. ``push_towards_centre``.
        params_model: its parameter section (``actions.primitives.<name>``).
        act: ``(scene, params, rng) -> ActionOutcome``: acts on ``scene`` in place and
            settles it; draws every random value from ``rng`` (no other randomness).
        doc: one line for the docs and ``outcome list``.
        pusher: whether its scene needs the kinematic pusher body.
        needs: the ``tasks.<task>`` keys it reads (a task without them cannot list it).
        hooks: the optional :class:`~stages.tasks.base.Task` hooks it calls (a task without
            them cannot list it).
        needs_unless: a Task hook that, where the task has it, the primitive uses in place
            of the ``needs`` keys (``release_again``: a task's own release).
    """

    name: str
    params_model: type[ActionParams]
    act: Callable[[ActionScene, Any, np.random.Generator], ActionOutcome]
    doc: str
    pusher: bool = False
    needs: tuple[str, ...] = ()
    hooks: tuple[str, ...] = ()
    needs_unless: str | None = None

    def missing(self, task: Task) -> list[str]:
        """What ``task`` lacks for this primitive: ``tasks.<task>.<key>`` and ``Task.<hook>`` names."""
        hooks = [f"Task.{h}" for h in self.hooks if getattr(task, h) is None]
        if self.needs_unless is not None and getattr(task, self.needs_unless) is not None:
            return hooks
        fields = task.params_model.model_fields
        return hooks + [f"tasks.{task.name}.{k}" for k in self.needs if k not in fields]


PRIMITIVES: Registry[Primitive] = Registry("action primitive")

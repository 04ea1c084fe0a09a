"""Registered tasks. Importing this package registers every task with :data:`TASKS`."""

from stages.tasks import cuboid_placement  # noqa: F401 - registers its tasks
from stages.tasks.base import TASKS, EpisodeResult, SceneBox, Task

__all__ = ["TASKS", "EpisodeResult", "SceneBox", "Task"]

"""Registered tasks. Importing this package registers every task with :data:`TASKS`."""

import os

# MuJoCo picks its OpenGL back end when it is first imported. The factory renders
# headless (no display, no GPU), so default to EGL (Mesa); a user's MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")

from stages.tasks.base import TASKS, EpisodeResult, SceneBox, Task  # noqa: E402
from stages.tasks.clutter import task as clutter_task  # noqa: E402,F401 - registers its tasks
from stages.tasks.cuboid import task as cuboid_task  # noqa: E402,F401
from stages.tasks.piles import task as piles_task  # noqa: E402,F401
from stages.tasks.stacking import task as stacking_task  # noqa: E402,F401

__all__ = ["TASKS", "EpisodeResult", "SceneBox", "Task"]

"""Registered tasks. Importing this package registers every task with :data:`TASKS`."""

import os

# MuJoCo picks its OpenGL back end when it is first imported. The factory renders
# headless (no display, no GPU), so default to EGL (Mesa); a user's MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")

from stages.tasks import clutter_placement, cuboid_placement, piles, stacking  # noqa: E402,F401 - registers its tasks
from stages.tasks.base import TASKS, EpisodeResult, SceneBox, Task  # noqa: E402

__all__ = ["TASKS", "EpisodeResult", "SceneBox", "Task"]

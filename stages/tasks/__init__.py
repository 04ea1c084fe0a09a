"""The tasks: every subpackage of this package is a task family that registers its tasks
with :data:`TASKS` when it is imported, and importing this package imports each of them.

A new task is one such package (its ``__init__`` registers a :class:`Task`) and one
``tasks.<name>`` block in ``params.yaml``; ``outcome dvc-yaml --write`` then adds its stages
to ``dvc.yaml``. Shared parts: :mod:`stages.tasks.base` (the interface and registry),
:mod:`stages.tasks.settings` (a placement task's render, preprocess and train blocks),
:mod:`stages.tasks.physics` (settling), :mod:`stages.tasks.container`,
:mod:`stages.tasks.placement_features`, :mod:`stages.tasks.ycb`.
"""

import importlib
import pkgutil

from stages.tasks.base import TASKS, EpisodeResult, SceneBox, Task

FAMILIES = tuple(sorted(m.name for m in pkgutil.iter_modules(__path__) if m.ispkg))
for _family in FAMILIES:
    importlib.import_module(f"{__name__}.{_family}")

__all__ = ["FAMILIES", "TASKS", "EpisodeResult", "SceneBox", "Task"]

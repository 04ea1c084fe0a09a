"""The pipeline's stages, grouped by what they do, and the libraries and tasks they run on.

Stage families (each declares its stages in its ``STAGES``; :mod:`stages.catalogue`
gathers them): :mod:`stages.placement` (simulate, features), :mod:`stages.modes` (modes,
labels), :mod:`stages.imaging` (render, preprocess and the robust sets),
:mod:`stages.learning` (train, evaluate, ensemble), :mod:`stages.piles` (stiction,
perception, plots), :mod:`stages.bandit`.

Below them: the tasks (:mod:`stages.tasks`) and the libraries :mod:`stages.depth`,
:mod:`stages.stiction` and :mod:`stages.models`. Imports only go down: the CLI
(:mod:`cli`) on top, then the catalogue, the families, the tasks, the libraries, and
:mod:`pipeline` and :mod:`schemas` at the bottom.
"""

import os

# MuJoCo picks its OpenGL back end when it is first imported, and every stage module is
# imported through this package. The factory renders headless (no display, no GPU), so
# default to EGL (Mesa); a user's MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")

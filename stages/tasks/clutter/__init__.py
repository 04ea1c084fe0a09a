"""Placement in clutter (SPEC A2): the mustard bottle released into a cluttered YCB bin."""

from stages.tasks.clutter import task  # noqa: F401 - registers clutter_placement

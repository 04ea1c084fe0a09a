"""Stacking (SPEC A3): one more YCB box released onto a settled stack."""

from stages.tasks.stacking import task  # noqa: F401 - registers stacking

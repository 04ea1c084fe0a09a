"""Piles of heavy objects (SPEC B): dropped one by one into a loose pile."""

from stages.tasks.piles import task  # noqa: F401 - registers piles

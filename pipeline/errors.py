"""Typed errors of outcome-factory.

Every error a user can cause derives from :class:`FactoryError`; the CLI prints its
message (which names the key, file or value at fault and what was expected) and exits
non-zero without a traceback. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class FactoryError(Exception):
    """Base class of the errors a user can cause and fix."""


class ConfigError(FactoryError, ValueError):
    """A parameter is unknown, of the wrong type or outside its allowed range."""


class SchemaError(FactoryError):
    """An artefact is missing, of another schema or of another schema version."""


class StageError(FactoryError):
    """A stage could not produce its outputs (for example, shards failed after retries)."""


class InputError(FactoryError, ValueError):
    """A user-supplied file or value (an image, a labels file, a pose) is unusable."""

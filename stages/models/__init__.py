"""Outcome models: a registry of architectures, data, training.

The registry and the architectures need torch; they load on first use of
``create_model``, ``list_models``, ``MODELS`` or ``InputSpec`` from this package, so that
light modules such as :mod:`stages.models.split` import without torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_PUBLIC = ("MODELS", "InputSpec", "create_model", "list_models")

__all__ = list(_PUBLIC)


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'stages.models' has no attribute {name!r}")
    registry = importlib.import_module("stages.models.registry")
    registry.load_architectures()
    return getattr(registry, name)

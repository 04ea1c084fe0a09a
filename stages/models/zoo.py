"""Every architecture, registered: the model registry's users import it from here.

Importing an architecture module registers its builders (:func:`stages.models.registry.register_model`);
this module imports each of them, so :data:`MODELS` is complete wherever it is imported from.
A new architecture is one module and one line here.
"""

from __future__ import annotations

from stages.models import ensemble, resnet, segmenter, small_cnn  # noqa: F401 - each registers its builders
from stages.models.registry import MODELS, InputSpec, ModelEntry, create_model, list_models

__all__ = ["MODELS", "InputSpec", "ModelEntry", "create_model", "list_models"]

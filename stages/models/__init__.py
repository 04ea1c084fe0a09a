"""Outcome models: a registry of architectures (import registers them), data, training."""

from stages.models import resnet, segmenter, small_cnn  # noqa: F401 - registers the models
from stages.models.registry import MODELS, InputSpec, create_model, list_models

__all__ = ["MODELS", "InputSpec", "create_model", "list_models"]

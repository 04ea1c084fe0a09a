"""Outcome models: a registry of architectures (:mod:`stages.models.zoo`), their data, training
and checkpoints.

- :mod:`~stages.models.registry`: ``register_model`` and ``create_model``, after timm;
- :mod:`~stages.models.zoo`: every architecture registered (``small_cnn``, ``segmenter``,
  ``resnet``, ``ensemble``): import ``MODELS``, ``create_model`` and ``InputSpec`` from it;
- :mod:`~stages.models.data`, :mod:`~stages.models.split`: the preprocessed images and the
  split by episode (no torch in ``split``);
- :mod:`~stages.models.trainer`, :mod:`~stages.models.auxiliary`, :mod:`~stages.models.metrics`,
  :mod:`~stages.models.checkpoint`: fitting, scoring and saving.
"""

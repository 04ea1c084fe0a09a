"""An ensemble of trained classifiers of one task: the mean of their class probabilities.

The ``ensemble`` stage (:mod:`stages.learning.ensemble`) assembles one from checkpoints that the
``train`` stage wrote, for example a task's own ``cnn_small`` with its raw-depth and ResNet
variants. Each member reads its own input channels out of the ensemble's input, the union
of the members' channels, so the ensemble is one model with one :class:`InputSpec` and
loads, evaluates and predicts like any other checkpoint.

The output is ``log(mean_i softmax(member_i(x)))``: a softmax of it gives the averaged
probabilities back, and its argmax is the ensemble's vote.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from pipeline.errors import ConfigError
from stages.models.registry import InputSpec, create_model, register_model


class EnsembleClassifier(nn.Module):
    """Member classifiers, each fed its channels of the input, their probabilities averaged."""

    def __init__(self, num_classes: int, input_spec: InputSpec, members: list[dict[str, Any]]):
        super().__init__()
        self.input_spec, self.num_classes = input_spec, num_classes
        modules, index = [], []
        for member in members:
            channels = tuple(member["channels"])
            missing = [c for c in channels if c not in input_spec.channels]
            if missing:
                raise ConfigError(f"ensemble member {member['model']!r} reads channels {missing} that the "
                                  f"ensemble's input {list(input_spec.channels)} lacks")
            spec = InputSpec(channels=channels, height=input_spec.height, width=input_spec.width)
            model = create_model(member["model"], num_classes=num_classes, input_spec=spec, **member.get("kwargs", {}))
            if model.kind != "classifier":
                raise ConfigError(f"ensemble member {member['model']!r} is a {model.kind}; an ensemble averages classifiers")
            modules.append(model)
            index.append(torch.tensor([input_spec.channels.index(c) for c in channels]))
        self.members = nn.ModuleList(modules)
        for i, channels in enumerate(index):  # buffers, so .to(device) moves them with the weights
            self.register_buffer(f"channels_{i}", channels, persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        probabilities = sum(torch.softmax(member(x[:, getattr(self, f"channels_{i}")]).float(), dim=1)
                            for i, member in enumerate(self.members))
        return torch.log(probabilities / len(self.members))


@register_model("classifier", assembled=True)
def ensemble(num_classes: int, input_spec: InputSpec, members: list[dict[str, Any]] | None = None) -> EnsembleClassifier:
    """Mean probabilities of trained classifiers (assembled by the ensemble stage, not trained)."""
    if not members or len(members) < 2:
        raise ConfigError("an ensemble needs members=[{model, channels, kwargs}, ...], at least two; the ensemble "
                          "stage assembles one from trained models (train.ensembles), it is not trained itself")
    return EnsembleClassifier(num_classes, input_spec, members)

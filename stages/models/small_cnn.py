"""A small, fast CNN classifier for depth-gradient images (its speed: docs/performance.md)."""

from __future__ import annotations

import torch
from torch import nn

from stages.models.registry import InputSpec, register_model


def conv_block(c_in: int, c_out: int) -> nn.Sequential:
    """3x3 conv (stride 2) -> batch norm -> ReLU -> 3x3 conv -> batch norm -> ReLU: halves H and W."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
    )


class SmallCNN(nn.Module):
    """Four stride-2 blocks, global average pooling, dropout and a linear head."""

    def __init__(self, num_classes: int, input_spec: InputSpec, widths: tuple[int, ...] = (8, 16, 32, 64), dropout: float = 0.2):
        super().__init__()
        self.input_spec, self.num_classes = input_spec, num_classes
        channels = [len(input_spec.channels), *widths]
        self.features = nn.Sequential(*(conv_block(a, b) for a, b in zip(channels, channels[1:])))
        self.head = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Dropout(dropout), nn.Linear(widths[-1], num_classes))

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.forward_features(x))


# Its layers are thin (8 to 64 channels), so batch norm and ReLU passes weigh as much as
# the convolutions, and torch.compile fuses them (train.compile: auto compiles it; resnet_slim
# and unet_small gained nothing so; docs/performance.md, "Measured choices").
@register_model("classifier", compiles=True)
def cnn_small(num_classes: int, input_spec: InputSpec, **kwargs) -> SmallCNN:
    """Small fast CNN classifier (8-16-32-64 channels)."""
    return SmallCNN(num_classes, input_spec, **kwargs)

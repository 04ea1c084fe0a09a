"""ResNet classifiers (He et al. 2016, the thesis's classifier family), stems adapted to the input channels.

``resnet18_depth`` is torchvision's ResNet-18 as it is. ``resnet_slim`` stacks the same
torchvision ``BasicBlock`` residual units in a narrower, shallower network (by default
ResNet-10 at half width: about an eighth of ResNet-18's compute), so a CPU trains it in
the time budget of ``dvc repro``.
"""

from __future__ import annotations

import torch
from torch import nn
from torchvision.models import resnet18
from torchvision.models.resnet import BasicBlock, conv1x1

from stages.models.registry import InputSpec, register_model


@register_model("classifier")
def resnet18_depth(num_classes: int, input_spec: InputSpec, **kwargs) -> nn.Module:
    """torchvision ResNet-18 (random init), first conv taking the depth channels, new head."""
    model = resnet18(weights=None, num_classes=num_classes, **kwargs)
    # The stem sees Sobel/depth channels, not RGB: same shape of filter, other channel count.
    model.conv1 = nn.Conv2d(len(input_spec.channels), 64, kernel_size=7, stride=2, padding=3, bias=False)
    model.input_spec, model.num_classes = input_spec, num_classes
    return model


class SlimResNet(nn.Module):
    """ResNet stem (7x7 stride-2 conv, max pool), four stages of ``BasicBlock`` units of
    ``width``, 2, 4 and 8 x ``width`` channels (stride 2 from the second), average pooling
    and a linear head."""

    def __init__(self, num_classes: int, input_spec: InputSpec, layers: tuple[int, ...] = (1, 1, 1, 1), width: int = 32):
        super().__init__()
        self.input_spec, self.num_classes = input_spec, num_classes
        self.stem = nn.Sequential(
            nn.Conv2d(len(input_spec.channels), width, kernel_size=7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(width), nn.ReLU(inplace=True), nn.MaxPool2d(kernel_size=3, stride=2, padding=1),
        )
        stages, inplanes = [], width
        for i, blocks in enumerate(layers):
            planes, stride = width * 2**i, 1 if i == 0 else 2
            downsample = None
            if stride != 1 or inplanes != planes:  # the shortcut must match the block's output shape
                downsample = nn.Sequential(conv1x1(inplanes, planes, stride), nn.BatchNorm2d(planes))
            units = [BasicBlock(inplanes, planes, stride, downsample)] + [BasicBlock(planes, planes) for _ in range(blocks - 1)]
            stages.append(nn.Sequential(*units))
            inplanes = planes
        self.stages = nn.Sequential(*stages)
        self.head = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(inplanes, num_classes))
        # Channels-last (NHWC) weights and activations: oneDNN's convolutions of these narrow
        # residual units train faster so on a CPU (docs/performance.md, "Measured choices").
        self.to(memory_format=torch.channels_last)

    def forward(self, x):
        return self.head(self.stages(self.stem(x.contiguous(memory_format=torch.channels_last))))


@register_model("classifier")
def resnet_slim(num_classes: int, input_spec: InputSpec, **kwargs) -> SlimResNet:
    """Narrow ResNet of torchvision BasicBlocks (default ResNet-10, 32-64-128-256 channels)."""
    return SlimResNet(num_classes, input_spec, **kwargs)

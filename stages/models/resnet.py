"""torchvision's ResNet-18 as an outcome classifier, its stem adapted to the input channels."""

from __future__ import annotations

from torch import nn
from torchvision.models import resnet18

from stages.models.registry import InputSpec, register_model


@register_model("classifier")
def resnet18_depth(num_classes: int, input_spec: InputSpec, **kwargs) -> nn.Module:
    """torchvision ResNet-18 (random init), first conv taking the depth channels, new head."""
    model = resnet18(weights=None, num_classes=num_classes, **kwargs)
    # The stem sees Sobel/depth channels, not RGB: same shape of filter, other channel count.
    model.conv1 = nn.Conv2d(len(input_spec.channels), 64, kernel_size=7, stride=2, padding=3, bias=False)
    model.input_spec, model.num_classes = input_spec, num_classes
    return model

"""A fully convolutional segmenter (the thesis's MultiNet role): pixel-wise modes, container, background.

A small U-Net: the encoder of :mod:`stages.models.small_cnn`, a decoder that upsamples
back to the input size with skip connections, and a 1x1 classifier per pixel.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from stages.models.registry import InputSpec, register_model
from stages.models.small_cnn import conv_block


def _refine(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class SmallUNet(nn.Module):
    def __init__(self, num_classes: int, input_spec: InputSpec, widths: tuple[int, ...] = (8, 16, 32, 64)):
        super().__init__()
        self.input_spec, self.num_classes = input_spec, num_classes
        channels = [len(input_spec.channels), *widths]
        self.down = nn.ModuleList(conv_block(a, b) for a, b in zip(channels, channels[1:]))
        # decoder: from the deepest level back up to the first block's resolution
        self.up = nn.ModuleList(_refine(widths[i + 1] + widths[i], widths[i]) for i in reversed(range(len(widths) - 1)))
        self.classify = nn.Conv2d(widths[0], num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        skips = []
        for block in self.down:
            x = block(x)
            skips.append(x)
        x = skips.pop()
        for block in self.up:
            skip = skips.pop()
            x = block(torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False), skip], 1))
        return F.interpolate(self.classify(x), size=size, mode="bilinear", align_corners=False)


# Its full-resolution layers are thin (8 channels at 64x64): in fp32 on a CPU, oneDNN's NHWC
# kernels train it faster (train.channels_last: auto; docs/performance.md, "Measured choices").
@register_model("segmenter", channels_last=True)
def unet_small(num_classes: int, input_spec: InputSpec, **kwargs) -> SmallUNet:
    """Small U-Net segmenter: per-pixel class logits at the input size."""
    return SmallUNet(num_classes, input_spec, **kwargs)

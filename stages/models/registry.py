"""The model registry, after timm: builder functions registered by name, one factory.

An architecture is one module with a builder decorated by :func:`register_model`,
imported by :mod:`stages.models.zoo`, where the registry's users import it from (the
builders register themselves when their module is imported). The trainer only calls
:func:`create_model` and relies on the narrow interface below, so a new architecture
never touches the trainer:

- ``forward(x)``: classifiers give logits (N, classes); segmenters logits (N, classes, H, W);
- ``input_spec``: the :class:`InputSpec` the model expects, which training, evaluation and
  ``outcome predict`` read instead of redefining it;
- ``kind``: ``"classifier"`` or ``"segmenter"``;
- ``num_classes``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

from torch import nn

from pipeline.registry import Registry

KINDS = ("classifier", "segmenter")


@dataclass(frozen=True)
class InputSpec:
    """What a model eats: channel names, size (px) and normalisation of the inputs.

    ``preprocessing_version`` is the version of the ``depth.preprocessed`` schema the
    channels follow; a checkpoint from another version is refused, not silently misused.
    """

    channels: tuple[str, ...] = ("gx", "gy", "magnitude")
    height: int = 128
    width: int = 128
    normalisation: str = "(value - 2^(B-1)) / 2^(B-1), in [-1, 1]"
    preprocessing_version: int = 1

    def as_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["channels"] = list(self.channels)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "InputSpec":
        return cls(**{**data, "channels": tuple(data["channels"])})


@dataclass(frozen=True)
class ModelEntry:
    """A registered architecture: its builder and kind."""

    builder: Callable[..., nn.Module]
    kind: str
    doc: str
    assembled: bool = False  # built from trained models (an ensemble), never trained itself
    compiles: bool = False  # trains measurably faster under torch.compile on a CPU (train.compile: auto)
    channels_last: bool = False  # trains measurably faster in NHWC layout in fp32 on a CPU (train.channels_last: auto)


MODELS: Registry[ModelEntry] = Registry("model")


def register_model(kind: str, assembled: bool = False, compiles: bool = False,
                   channels_last: bool = False) -> Callable[[Callable[..., nn.Module]], Callable[..., nn.Module]]:
    """Register a builder ``fn(num_classes, input_spec, **kwargs) -> nn.Module`` under its name;
    ``assembled``: a model made of trained models (:mod:`stages.models.ensemble`), which the
    train stage refuses; ``compiles``: training it through ``torch.compile`` was measured
    faster on a CPU, so ``train.compile: auto`` compiles it; ``channels_last``: training it in
    NHWC memory layout was measured faster in fp32 on a CPU (``train.channels_last: auto``)."""
    if kind not in KINDS:
        raise ValueError(f"model kind must be one of {KINDS}, not {kind!r}")

    def decorate(builder: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
        MODELS.add(builder.__name__, ModelEntry(builder, kind, (builder.__doc__ or "").strip().split("\n")[0], assembled,
                                                compiles, channels_last))
        return builder

    return decorate


def create_model(name: str, num_classes: int, input_spec: InputSpec | None = None, **kwargs: Any) -> nn.Module:
    """Build the registered model ``name``; keyword arguments set to None keep the model's defaults."""
    entry = MODELS.get(name)
    kwargs = {k: v for k, v in kwargs.items() if v is not None}  # a None from params never overrides a default
    model = entry.builder(num_classes=num_classes, input_spec=input_spec or InputSpec(), **kwargs)
    model.kind = entry.kind
    model.model_name = name
    return model


def list_models(kind: str | None = None, trainable: bool = False) -> list[str]:
    """Registered model names, of ``kind`` if given; ``trainable``: without the assembled ones."""
    return [n for n in MODELS.names() if (kind is None or MODELS.get(n).kind == kind)
            and not (trainable and MODELS.get(n).assembled)]

"""What a placement task says about its own images and models: the ``render``, ``preprocess``
and ``train`` blocks of ``tasks.<task>`` in ``params.yaml``.

Every placement task's params model derives from :class:`PlacementTaskParams`, whose
defaults (overridden in the task's declaration) make the task's camera, plane removal,
input channels, model and epochs; the stage sections (``render``, ``preprocess``,
``train``) hold what every task shares. A key left ``None`` or empty here takes that
section's value. Simulation never reads these blocks (:meth:`PlacementTaskParams.scene`).
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import Field, field_validator

from pipeline.errors import ConfigError
from pipeline.params import Section, with_keys
from stages.depth.bitmap import BitmapParams
from stages.depth.planes import PlaneRemovalParams
from stages.depth.sobel import INPUT_CHANNELS, Channel
from stages.depth.viewpoint import ViewpointParams
from stages.tasks.base import TaskParams

PIPELINE_BLOCKS = ("render", "preprocess", "train")


def _with_keys(section: Any, keys: dict[str, Any], where: str) -> Any:
    try:
        return with_keys(section, keys)
    except ValueError as error:
        raise ConfigError(f"{where}: {error}") from None


def _distinct(channels: tuple[str, ...] | None) -> tuple[str, ...] | None:
    if channels is not None and (not channels or len(set(channels)) != len(channels)):
        raise ValueError(f"expected distinct channel names from {list(INPUT_CHANNELS)}, got {list(channels)}")
    return channels


class _Settings(Section):
    """A block with mapping values that still hashes (task params key per-process caches)."""

    def __hash__(self) -> int:
        return hash(json.dumps(self.model_dump(mode="json"), sort_keys=True))


class RenderSettings(_Settings):
    """``tasks.<task>.render``: how ``render`` and ``render_robust`` see this task."""

    viewpoint: dict[str, Any] = Field(
        {}, description="the render.viewpoint keys that differ for this task (e.g. a closer, steeper camera)")
    plane_removal: bool = Field(
        False, description="remove the RANSAC ground plane from its frames (render.plane_removal says how)")

    @field_validator("viewpoint")
    @classmethod
    def _viewpoint_keys(cls, value: dict[str, Any]) -> dict[str, Any]:
        with_keys(ViewpointParams(), value)  # unknown keys and bad ranges fail here, named
        return value

    def viewpoint_within(self, viewpoint: ViewpointParams, task: str) -> ViewpointParams:
        """``render.viewpoint`` with this task's own keys."""
        return _with_keys(viewpoint, self.viewpoint, f"tasks.{task}.render.viewpoint")

    def plane_removal_within(self, plane_removal: PlaneRemovalParams) -> PlaneRemovalParams:
        """``render.plane_removal``, enabled when switched on there and for this task."""
        return plane_removal.model_copy(update={"enabled": plane_removal.enabled and self.plane_removal})


class PreprocessSettings(_Settings):
    """``tasks.<task>.preprocess``: the input channels written for this task, and its crop."""

    channels: tuple[Channel, ...] | None = Field(
        None, description="input channels written (stages/depth/sobel.py); none: preprocess.channels")
    bitmap: dict[str, Any] = Field({}, description="the preprocess.bitmap keys that differ for this task")

    @field_validator("channels")
    @classmethod
    def _distinct_channels(cls, value: tuple[str, ...] | None) -> tuple[str, ...] | None:
        return _distinct(value)

    @field_validator("bitmap")
    @classmethod
    def _bitmap_keys(cls, value: dict[str, Any]) -> dict[str, Any]:
        with_keys(BitmapParams(), value)
        return value

    def bitmap_within(self, bitmap: BitmapParams, task: str) -> BitmapParams:
        """``preprocess.bitmap`` with this task's own keys."""
        return _with_keys(bitmap, self.bitmap, f"tasks.{task}.preprocess.bitmap")

    def channels_or(self, default: tuple[str, ...]) -> tuple[str, ...]:
        """The channels written for this task: its own, else ``default`` (``preprocess.channels``)."""
        return tuple(self.channels if self.channels is not None else default)


class TrainSettings(_Settings):
    """``tasks.<task>.train``: the task's own model (``models/<task>/``) and how long it trains."""

    model: str = Field("cnn_small", description="registered model name (outcome list)")
    model_kwargs: dict[str, Any] = Field({}, description="keyword arguments of the model builder")
    channels: tuple[Channel, ...] | None = Field(
        None, description="input channels, a subset of the preprocessed ones; none: train.channels")
    epochs: int | None = Field(None, ge=1, le=1000, description="epochs of the task's models; none: train.epochs")
    aux_features: tuple[str, ...] = Field(
        (), description="outcome features its classifiers also regress while training (stages/models/auxiliary.py)")

    @field_validator("channels")
    @classmethod
    def _distinct_channels(cls, value: tuple[str, ...] | None) -> tuple[str, ...] | None:
        return _distinct(value)

    def channels_or(self, default: tuple[str, ...]) -> tuple[str, ...]:
        """The channels the task's own model reads: its own, else ``default`` (``train.channels``)."""
        return tuple(self.channels if self.channels is not None else default)


class PlacementTaskParams(TaskParams):
    """The blocks every placement task's ``tasks.<task>`` has beside its scene's keys."""

    render: RenderSettings = RenderSettings()
    preprocess: PreprocessSettings = PreprocessSettings()
    train: TrainSettings = TrainSettings()

    def scene(self) -> dict[str, Any]:
        """The keys that shape the simulated episodes: everything but the pipeline blocks."""
        return self.model_dump(mode="json", exclude=set(PIPELINE_BLOCKS))

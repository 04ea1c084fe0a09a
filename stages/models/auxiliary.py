"""Auxiliary geometry targets: a classifier also regresses outcome features of the judged placement.

A mode is a region of the outcome feature space, and some of its borders are thresholds
on one feature: the clutter task's "centroid above the rim" begins where
``centroid_above_rim_m`` crosses zero. Learning only the class gives the network no hint
of how far an image lies from that border. Regressing the features too (multi-task
learning) does: during training a linear head on the classifier's pooled features (the
input of its last ``nn.Linear``) predicts the standardised features, and its smooth-L1
loss, times ``weight``, joins the cross-entropy. The head is dropped after training: the
checkpoint, ``evaluate`` and ``outcome predict`` see the classifier alone.

Only features a left-right mirror of the view leaves unchanged may be used (distances,
heights, ``max(|x|, |y|)``), since training mirrors images (``train.flip_augment``).

On ``clutter_placement`` the gain was within the spread between initialisations
(docs/models.md), so ``tasks.<task>.train.aux_features`` is empty by default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import torch
import torch.nn.functional as F
from torch import nn

from pipeline.errors import ConfigError, StageError

CLIP_SD = 3.0  # standardised targets are clipped here: a bottle 2 m away teaches nothing more than one 0.5 m away
SMOOTH_L1_BETA = 0.1  # in standard deviations: quadratic near the target, linear beyond


@dataclass(frozen=True)
class AuxiliaryTargets:
    """Standardised (N, k) targets of the images, the features' names and their train-split scaling."""

    values: torch.Tensor
    names: tuple[str, ...]
    mean: tuple[float, ...]
    scale: tuple[float, ...]


def auxiliary_targets(features: pa.Table, episodes: np.ndarray, names: tuple[str, ...], train: np.ndarray,
                      source: str) -> AuxiliaryTargets:
    """Each image's judged-placement features, standardised by the training images' mean and sd.

    Args:
        features: The task's features table (one judged placement per episode).
        episodes: (N,) episode of each image.
        names: The feature columns to regress.
        train: (N,) True for the training images (the scaling uses them only).
        source: The features file, for messages.

    Raises:
        ConfigError: A name that is not a numeric feature column.
        StageError: An episode with no or several placements in ``features``.
    """
    numeric = [f.name for f in features.schema if pa.types.is_integer(f.type) or pa.types.is_floating(f.type)]
    unknown = [n for n in names if n not in numeric or n in ("episode", "object")]
    if unknown:
        raise ConfigError(f"aux_features: {unknown} are not numeric features of {source} "
                          f"(have: {', '.join(n for n in numeric if n not in ('episode', 'object'))})")
    episode_column = features.column("episode").to_numpy()
    if len(np.unique(episode_column)) != len(episode_column):
        raise StageError(f"{source}: several placements per episode; auxiliary targets need one judged placement each")
    row_of = {int(e): i for i, e in enumerate(episode_column)}
    missing = sorted({int(e) for e in episodes} - row_of.keys())
    if missing:
        raise StageError(f"{source}: no features for episodes {missing[:5]} of the preprocessed images; rerun features")
    rows = np.array([row_of[int(e)] for e in episodes], dtype=np.int64)
    raw = np.stack([features.column(n).to_numpy(zero_copy_only=False).astype(np.float64)[rows] for n in names], axis=1)
    mean, scale = raw[train].mean(axis=0), raw[train].std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)  # a constant feature regresses to zero
    values = np.clip((raw - mean) / scale, -CLIP_SD, CLIP_SD).astype(np.float32)
    return AuxiliaryTargets(torch.from_numpy(values), tuple(names), tuple(mean.tolist()), tuple(scale.tolist()))


class AuxiliaryHead(nn.Module):
    """A linear regression head on the input of ``classifier``'s last ``nn.Linear`` (its pooled features)."""

    def __init__(self, classifier: nn.Module, outputs: int) -> None:
        super().__init__()
        last = [m for m in classifier.modules() if isinstance(m, nn.Linear)]
        if not last:
            raise ConfigError(f"model {getattr(classifier, 'model_name', '?')!r} has no final nn.Linear to share "
                              "features with an auxiliary head; set its task's train.aux_features to []")
        self.linear = nn.Linear(last[-1].in_features, outputs)
        self._features: torch.Tensor | None = None
        self._hook = last[-1].register_forward_pre_hook(self._keep)

    def _keep(self, _module: nn.Module, inputs: tuple[torch.Tensor, ...]) -> None:
        self._features = inputs[0]

    def loss(self, targets: torch.Tensor) -> torch.Tensor:
        """Smooth-L1 loss of the last forward pass's features against ``targets`` (N, k)."""
        if self._features is None:
            raise RuntimeError("AuxiliaryHead.loss before a forward pass of the classifier")
        predicted = self.linear(self._features.float())
        return F.smooth_l1_loss(predicted, targets, beta=SMOOTH_L1_BETA)

    def detach(self) -> None:
        """Remove the hook: the classifier runs as if the head had never been there."""
        self._hook.remove()
        self._features = None

"""Scores of outcome models: top-1, per-mode precision/recall/F1, confusion, IoU, presence.

Presence/absence accuracy (SPEC A7, the thesis's segmentation metric): an image counts as
correct when exactly the modes truly present appear in the prediction and a majority of
the pixels whose true class is a mode are labelled correctly. A predicted class "appears"
when it covers at least ``min_pixels`` pixels, so a few stray pixels do not count as a
mode seen.
"""

from __future__ import annotations

import math

import numpy as np
from sklearn.metrics import confusion_matrix, precision_recall_fscore_support

IGNORE_INDEX = 255
Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson(successes: float, n: float, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of a binomial proportion; ``(0, 1)`` when ``n`` is 0.

    ``n`` may be an effective sample size (not a whole number), for a weighted proportion.
    """
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(max(p * (1 - p), 0.0) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def classification_scores(y_true: np.ndarray, y_pred: np.ndarray, classes: list[str]) -> dict:
    """Top-1 accuracy, balanced accuracy, per-class precision/recall/F1/support, confusion matrix.

    Every class's recall and precision come with their 95 % Wilson intervals
    (``recall_interval`` over its ``support`` images, ``precision_interval`` over the
    ``predicted`` images that the model gave it).
    """
    labels = list(range(len(classes)))
    precision, recall, f1, support = precision_recall_fscore_support(y_true, y_pred, labels=labels, zero_division=0)
    matrix = confusion_matrix(y_true, y_pred, labels=labels)
    present = support > 0
    hits, predicted = np.diag(matrix), matrix.sum(axis=0)

    def interval(k: int, n: int) -> list[float]:
        return [round(v, 4) for v in wilson(int(k), int(n))]

    return {
        "top1_accuracy": float((y_true == y_pred).mean()) if len(y_true) else float("nan"),
        "balanced_accuracy": float(recall[present].mean()) if present.any() else float("nan"),
        "per_mode": {c: {"precision": round(float(p), 4), "recall": round(float(r), 4), "f1": round(float(f), 4), "support": int(s),
                         "recall_interval": interval(hits[i], s), "predicted": int(predicted[i]),
                         "precision_interval": interval(hits[i], predicted[i])}
                     for i, (c, p, r, f, s) in enumerate(zip(classes, precision, recall, f1, support))},
        "confusion": matrix.tolist(),
        "images": len(y_true),
    }


def segmentation_scores(y_true: np.ndarray, y_pred: np.ndarray, classes: list[str], first_mode: int, min_pixels: int) -> dict:
    """Pixel accuracy, mean IoU over classes present, and presence/absence accuracy over images.

    ``y_true`` and ``y_pred`` have shape (N, H, W); ``first_mode`` is the first class index
    that is a mode (the classes before are background and container).
    """
    valid = y_true != IGNORE_INDEX
    ious = {}
    for c, name in enumerate(classes):
        truth, pred = (y_true == c) & valid, (y_pred == c) & valid
        union = (truth | pred).sum()
        if truth.any():
            ious[name] = float((truth & pred).sum() / union)
    correct = 0
    for truth_map, pred_map, ok in zip(y_true, y_pred, valid):
        true_modes = {c for c in range(first_mode, len(classes)) if ((truth_map == c) & ok).any()}
        counts = np.bincount(pred_map[ok].ravel(), minlength=len(classes))
        seen_modes = {c for c in range(first_mode, len(classes)) if counts[c] >= min_pixels}
        mode_pixels = ok & (truth_map >= first_mode)
        majority = (pred_map[mode_pixels] == truth_map[mode_pixels]).mean() > 0.5 if mode_pixels.any() else True
        correct += int(seen_modes == true_modes and majority)
    return {
        "pixel_accuracy": float((y_true == y_pred)[valid].mean()) if valid.any() else float("nan"),
        "mean_iou": float(np.mean(list(ious.values()))) if ious else float("nan"),
        "iou": {k: round(v, 4) for k, v in ious.items()},
        "presence_accuracy": correct / len(y_true) if len(y_true) else float("nan"),
        "images": len(y_true),
    }

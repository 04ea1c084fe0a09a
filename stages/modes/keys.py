"""Readable, stable mode keys.

Labellers attach corrective actions to mode keys, so a key must survive a rebuild with
another seed, more episodes or a change that leaves the mode structure alone:

1. **Slugs from what sets a mode apart.** For each feature, the standardised difference
   between the mode's mean and the other failures' mean. The key joins the words
   (:data:`schemas.features.FEATURE_WORDS`) of the first two features, in the task's
   priority order, whose difference exceeds ``min_difference`` standard deviations:
   ``outside-below-rim``. Signs and a fixed priority, not ranks, make the slug robust.
2. **Matching to the previous catalogue.** When a previous ``modes.json`` exists, the new
   modes are matched to its modes by centroid distance (in the current standardised
   space) with the Hungarian assignment; a match within ``match_max_distance`` reuses the
   old key. Unmatched new modes get their slug (suffixed ``-2``, ``-3`` on a clash); old
   modes left unmatched are reported as vanished, and an old mode nearest to several new
   ones as split.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass
class KeyChanges:
    """How this run's keys relate to the previous catalogue's."""

    kept: list[str] = field(default_factory=list)
    new: list[str] = field(default_factory=list)
    vanished: list[str] = field(default_factory=list)
    split: dict[str, list[str]] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"kept": self.kept, "new": self.new, "vanished": self.vanished, "split": self.split}


def slug(differences: dict[str, float], words: dict[str, tuple[str, str]], min_difference: float, max_words: int = 2) -> str:
    """A key like ``outside-below-rim`` from per-feature standardised differences."""
    parts = [
        words[name][1] if differences[name] > 0 else words[name][0]
        for name in words
        if name in differences and abs(differences[name]) >= min_difference
    ][:max_words]
    if not parts:  # nothing stands out: name the mode by its single largest difference
        name = max(differences, key=lambda n: abs(differences[n]))
        parts = [words.get(name, (f"low-{name}", f"high-{name}"))[int(differences[name] > 0)]]
    return "-".join(parts)


def _unique(key: str, taken: set[str]) -> str:
    candidate, n = key, 2
    while candidate in taken:
        candidate, n = f"{key}-{n}", n + 1
    return candidate


def assign_keys(
    centroids_z: np.ndarray,
    slugs: list[str],
    previous_keys: list[str],
    previous_centroids_z: np.ndarray,
    match_max_distance: float,
    reserved: set[str],
) -> tuple[list[str], KeyChanges]:
    """Keys for the current modes (rows of ``centroids_z``, standardised units)."""
    keys: list[str | None] = [None] * len(slugs)
    changes = KeyChanges()
    if len(previous_keys) and len(slugs):
        cost = np.linalg.norm(centroids_z[:, None, :] - previous_centroids_z[None, :, :], axis=2)
        for row, col in zip(*linear_sum_assignment(cost)):
            if cost[row, col] <= match_max_distance:
                keys[row] = previous_keys[col]
        nearest_previous = cost.argmin(axis=1)
        for col, old in enumerate(previous_keys):
            heirs = [i for i in range(len(slugs)) if nearest_previous[i] == col and cost[i, col] <= match_max_distance]
            if len(heirs) > 1:
                changes.split[old] = heirs  # filled with keys below
    taken = set(reserved) | {k for k in keys if k}
    for i, key in enumerate(keys):
        if key is None:
            keys[i] = _unique(slugs[i], taken)
            taken.add(keys[i])
            changes.new.append(keys[i])
        else:
            changes.kept.append(key)
    changes.vanished = [k for k in previous_keys if k not in keys]
    changes.split = {old: [keys[i] for i in heirs] for old, heirs in changes.split.items()}
    return [str(k) for k in keys], changes

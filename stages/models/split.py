"""The train/validation split by episode (SPEC A7: 95 % / 5 %), seeded and stable as data grows.

An episode's side depends only on (split seed, episode index): a hash, not a shuffle of
the dataset, so adding episodes never moves an existing episode to the other side and
every image of an episode stays on one side.
"""

from __future__ import annotations

import hashlib

import numpy as np


def validation_mask(episodes: np.ndarray, share: float, seed: int) -> np.ndarray:
    """True where an episode belongs to the validation side."""
    def unit(episode: int) -> float:
        digest = hashlib.sha256(f"{seed}:{int(episode)}".encode()).digest()
        return int.from_bytes(digest[:8], "little") / 2**64

    return np.array([unit(e) < share for e in episodes], dtype=bool)

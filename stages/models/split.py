"""The train/validation split by episode (SPEC A7: 95 % / 5 %), seeded and stable as data grows.

An episode's side depends only on (split seed, episode index): a hash, not a shuffle of
the dataset, so adding episodes never moves an existing episode to the other side and
every image of an episode stays on one side. The extra episodes of stage ``enrich`` (ids from
:data:`pipeline.runner.ENRICHED_FIRST_EPISODE`) are split by the same hash with a share of
their own, ``enrich.validation_share``, so that each rare mode's validation set reaches its
minimum without moving a nominal episode.
"""

from __future__ import annotations

import hashlib

import numpy as np

from pipeline.runner import ENRICHED_FIRST_EPISODE


def validation_mask(episodes: np.ndarray, share: float, seed: int, enriched_share: float | None = None) -> np.ndarray:
    """True where an episode belongs to the validation side: a nominal episode with
    probability ``share``, an extra episode of ``enrich`` with ``enriched_share`` (default:
    ``share``)."""
    def unit(episode: int) -> float:
        digest = hashlib.sha256(f"{seed}:{int(episode)}".encode()).digest()
        return int.from_bytes(digest[:8], "little") / 2**64

    extra = share if enriched_share is None else enriched_share
    return np.array([unit(e) < (extra if e >= ENRICHED_FIRST_EPISODE else share) for e in episodes], dtype=bool)

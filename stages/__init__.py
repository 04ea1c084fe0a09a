"""The pipeline's stages. :func:`load_stages` imports and so registers every stage."""

from __future__ import annotations


def load_stages() -> None:
    """Import every stage module (each registers itself with ``pipeline.stage.STAGES``)."""
    from stages.bandit import stage as bandit  # noqa: F401
    from stages.imaging import preprocess, render, robust  # noqa: F401
    from stages.learning import ensemble, evaluate, train  # noqa: F401
    from stages.modes import discovery, labels  # noqa: F401
    from stages.piles import perception, plots, stiction  # noqa: F401
    from stages.placement import features, simulate  # noqa: F401

"""The pipeline's stages. :func:`load_stages` imports and so registers every stage."""

from __future__ import annotations


def load_stages() -> None:
    """Import every stage module (each registers itself with ``pipeline.stage.STAGES``)."""
    from stages import ensemble, evaluate, features, labels, modes, simulate, train  # noqa: F401
    from stages.bandit import stage as bandit  # noqa: F401
    from stages import preprocess, render, robust  # noqa: F401
    from stages import pile_perception, stiction_plots, stiction_stage  # noqa: F401

"""Stages ``render_robust`` and ``preprocess_robust``: the second synthetic test set.

The validation episodes of the training split (``train.validation_share``,
``train.split_seed``), rendered again from other viewpoints with other sensor noise
(``render.seed`` replaced by ``evaluate.robust_seed``) and preprocessed alike, into
``datasets/<task>/depth_robust/`` and ``datasets/<task>/preprocessed_robust/``. The
``evaluate`` stage scores the model on it: a first check of robustness to viewpoint and
noise, on episodes the model never trained on.
"""

from __future__ import annotations

from typing import Any

from pipeline.errors import ConfigError
from pipeline.stage import StageContext
from stages.imaging.preprocess import preprocess_from
from stages.imaging.render import render_into
from stages.imaging.suite import validation_episodes


def run_render(ctx: StageContext) -> dict[str, Any]:
    seed = ctx.params.evaluate.robust_seed
    if seed == ctx.params.render.seed:
        raise ConfigError(f"evaluate.robust_seed = {seed} equals render.seed; the second test set needs other seeds")
    params = ctx.params.render.model_copy(update={"seed": seed})
    return render_into(ctx, params, ctx.paths.depth_robust_dir, keep_episodes=validation_episodes(ctx))


def run_preprocess(ctx: StageContext) -> dict[str, Any]:
    return preprocess_from(ctx, ctx.paths.depth_robust_dir, ctx.paths.preprocessed_robust_dir)



"""Imaging stages: synthetic Kinect depth of every outcome and the network inputs made from it.

- ``render`` (:mod:`stages.imaging.render`): a depth frame (and an instance mask) of every
  ``ok`` episode's final scene through the Kinect v1 model (:mod:`stages.depth`), into
  ``datasets/<task>/depth/`` as Parquet and MCAP (:mod:`stages.imaging.depth_mcap`);
- ``preprocess`` (:mod:`stages.imaging.preprocess`): bitmaps, Sobel channels and mode
  targets, into ``datasets/<task>/preprocessed/``;
- ``render_robust``, ``preprocess_robust`` (:mod:`stages.imaging.robust`): the validation
  episodes again from other views with other noise, the second synthetic test set.
"""

from __future__ import annotations

from pipeline.paths import TEMPLATE
from pipeline.stage import DvcStage, Output, StageSpec
from stages.imaging.params import PreprocessParams, RenderParams

EPISODES, FEATURES, MODES = str(TEMPLATE.episodes_dir), str(TEMPLATE.features), str(TEMPLATE.modes_dir / "modes.parquet")
ENRICHED = str(TEMPLATE.enriched_dir)  # stage enrich's extra episodes, rendered and preprocessed with the nominal ones
# The container boxes of the container_distance channel come from the episodes tables.
PREPROCESS_DEPS = (EPISODES, FEATURES, MODES, ENRICHED)
# The scene is rebuilt with simulate's physics; the task's own camera and plane removal.
RENDER_KEYS = ("render", "simulate.seed", "simulate.physics", "tasks.{task}.render")
PREPROCESS_KEYS = ("preprocess", "tasks.{task}.preprocess", "simulate.seed")
SPLIT_KEYS = ("train.validation_share", "train.split_seed", "enrich.validation_share")

STAGES = (
    StageSpec(
        "render", "synthetic Kinect depth frames of every episode's final scene", "stages.imaging.render:run",
        section=("render", RenderParams),
        dvc=(DvcStage(over="placement", params=RENDER_KEYS, deps=(EPISODES, ENRICHED, "assets/ycb"),
                      outs=(Output(str(TEMPLATE.depth_dir)),)),),
    ),
    StageSpec(
        "preprocess", "bitmaps, Sobel channels and mode targets from the depth frames", "stages.imaging.preprocess:run",
        section=("preprocess", PreprocessParams),
        dvc=(DvcStage(over="placement", params=PREPROCESS_KEYS, deps=(str(TEMPLATE.depth_dir), *PREPROCESS_DEPS),
                      outs=(Output(str(TEMPLATE.preprocessed_dir)),)),),
    ),
    StageSpec(
        "render_robust", "the validation episodes from other views with other noise", "stages.imaging.robust:run_render",
        dvc=(DvcStage(over="placement",
                      params=(*RENDER_KEYS, "evaluate.robust_seed", *SPLIT_KEYS),
                      deps=(EPISODES, ENRICHED, "assets/ycb"), outs=(Output(str(TEMPLATE.depth_robust_dir)),),
                      note="The second synthetic test set: the validation episodes from other views, other noise."),),
    ),
    StageSpec(
        "preprocess_robust", "network inputs of the second synthetic test set", "stages.imaging.robust:run_preprocess",
        dvc=(DvcStage(over="placement", params=PREPROCESS_KEYS,
                      deps=(str(TEMPLATE.depth_robust_dir), *PREPROCESS_DEPS),
                      outs=(Output(str(TEMPLATE.preprocessed_robust_dir)),)),),
    ),
    StageSpec(
        "render_shifts", "the validation episodes through every family of the robustness suite",
        "stages.imaging.suite:run_render",
        dvc=(DvcStage(over="placement", params=(*RENDER_KEYS, "evaluate.shifts", *SPLIT_KEYS),
                      deps=(EPISODES, ENRICHED, "assets/ycb"), outs=(Output(str(TEMPLATE.suite_depth_dir)),),
                      note="The robustness suite (evaluate.shifts): the validation episodes, one sensor shift a family."),),
    ),
    StageSpec(
        "preprocess_shifts", "network inputs of every family of the robustness suite", "stages.imaging.suite:run_preprocess",
        dvc=(DvcStage(over="placement", params=(*PREPROCESS_KEYS, "evaluate.shifts"),
                      deps=(str(TEMPLATE.suite_depth_dir), *PREPROCESS_DEPS),
                      outs=(Output(str(TEMPLATE.suite_preprocessed_dir)),)),),
    ),
)

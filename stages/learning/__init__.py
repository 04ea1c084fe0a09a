"""Learning stages: train, score and ensemble the outcome models (:mod:`stages.models`).

- ``train`` (:mod:`stages.learning.train`): the task's model, or a model variant of
  ``train.variants``, into ``models/<task>/`` (``variants/<name>/``);
- ``evaluate`` (:mod:`stages.learning.evaluate`): DVC metrics, a confusion plot and a model
  card of a trained model, variant or ensemble;
- ``ensemble`` (:mod:`stages.learning.ensemble`): trained classifiers of a task averaged
  into one model (``train.ensembles``), into ``models/<task>/ensembles/<name>/``.
"""

from __future__ import annotations

from pipeline.paths import TEMPLATE
from pipeline.stage import DvcStage, Output, StageSpec
from stages.learning.params import EvaluateParams, TrainParams

PREPROCESSED, FEATURES = str(TEMPLATE.preprocessed_dir), str(TEMPLATE.features)
VARIANT_DIR, ENSEMBLE_DIR = str(TEMPLATE.variant_dir("{variant}")), str(TEMPLATE.ensemble_dir("{variant}"))
# What a trained model records of the images it was made for (outcome predict rebuilds them),
# and the task's own blocks: its model, epochs, channels, crop and plane removal.
INPUT_KEYS = ("preprocess", "render.plane_removal", "render.intrinsics",
              "tasks.{task}.train", "tasks.{task}.preprocess", "tasks.{task}.render")
# The train keys every model of a task trains by (the task's own model also reads train.channels).
COMMON_KEYS = tuple(f"train.{k}" for k in TrainParams.model_fields if k not in ("channels", "variants", "ensembles"))
# The extra episodes of enrich are split with a share of their own.
COMMON_KEYS = (*COMMON_KEYS, "enrich.validation_share")
OWN_KEYS = ("train.channels", *COMMON_KEYS)
SCORE_KEYS = ("evaluate.presence_min_pixels", "evaluate.timing_runs", "evaluate.shifts")
SCORED = (PREPROCESSED, str(TEMPLATE.preprocessed_robust_dir), str(TEMPLATE.suite_preprocessed_dir))


def _history(folder: str) -> Output:
    return Output(f"{folder}/history.csv", kind="plots", plot={"x": "epoch", "y": "val_loss"})


def _scores(folder: str) -> tuple[Output, ...]:
    return (Output(f"{folder}/MODEL_CARD.md", cache=False),
            Output(f"{folder}/metrics.json", kind="metrics", cache=False),
            Output(f"{folder}/confusion.csv", kind="plots", cache=False,
                   plot={"template": "confusion", "x": "predicted", "y": "actual"}),
            Output(f"{folder}/shifts.csv", kind="plots", cache=False,
                   plot={"template": "bar_horizontal", "x": "score", "y": "family"}))


MODELS = str(TEMPLATE.models_dir)

STAGES = (
    StageSpec(
        "train", "train the task's outcome model or a model variant (registry: outcome list)",
        "stages.learning.train:run", section=("train", TrainParams),
        dvc=(
            DvcStage(over="placement", params=(*OWN_KEYS, *INPUT_KEYS), deps=(PREPROCESSED, FEATURES),
                     outs=(Output(f"{MODELS}/model.pt"), _history(MODELS))),
            DvcStage(over="variants", name="train_variant", params=("train.variants.{variant}", *COMMON_KEYS, *INPUT_KEYS),
                     deps=(PREPROCESSED, FEATURES), outs=(Output(f"{VARIANT_DIR}/model.pt"), _history(VARIANT_DIR)),
                     note="Model variants (params.yaml train.variants): other models of a task, on the same images."),
        ),
    ),
    StageSpec(
        "evaluate", "score a trained model or variant: DVC metrics, confusion plot, model card",
        "stages.learning.evaluate:run", section=("evaluate", EvaluateParams),
        dvc=(
            DvcStage(over="placement", params=SCORE_KEYS, deps=(f"{MODELS}/model.pt", *SCORED), outs=_scores(MODELS)),
            DvcStage(over="variants", name="evaluate_variant", params=SCORE_KEYS,
                     deps=(f"{VARIANT_DIR}/model.pt", *SCORED), outs=_scores(VARIANT_DIR)),
            DvcStage(over="ensembles", name="evaluate_ensemble", params=SCORE_KEYS,
                     deps=(f"{ENSEMBLE_DIR}/model.pt", *SCORED), outs=_scores(ENSEMBLE_DIR)),
        ),
    ),
    StageSpec(
        "ensemble", "average trained classifiers of a task into one model (train.ensembles)",
        "stages.learning.ensemble:run",
        dvc=(DvcStage(over="ensembles", params=("train.ensembles.{variant}",),
                      deps=(f"{MODELS}/model.pt", f"{MODELS}/variants"), outs=(Output(f"{ENSEMBLE_DIR}/model.pt"),),
                      note="Ensembles (params.yaml train.ensembles): a task's trained classifiers, probabilities "
                           "averaged. dvc.yaml cannot list each ensemble's members, so it depends on all of the "
                           "task's models."),),
    ),
)

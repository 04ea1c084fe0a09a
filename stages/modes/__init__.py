"""Mode stages: discover failure modes with DBSCAN, key them, and attach corrective actions.

- ``modes`` (:mod:`stages.modes.discovery`): a scored DBSCAN sweep over the standardised
  failure features (:mod:`stages.modes.clustering`), readable keys that stay stable across
  rebuilds (:mod:`stages.modes.keys`), the catalogue ``modes.json``
  (:mod:`stages.modes.catalogue`);
- ``labels`` (:mod:`stages.modes.labels`): the labellers' ``labels/<task>.yaml`` checked
  against the modes and the primitives each task tries, into ``modes/actions.json``;
- ``enrich`` (:mod:`stages.modes.enrich`): extra episodes drawn where the rare modes arise
  (:mod:`stages.modes.proposal`), until every mode has its minimum of images, into ``enriched/``;
- ``actions`` (:mod:`stages.modes.actions`): the corrective-action primitives
  (:mod:`stages.actions`) tried on each mode's failures in MuJoCo, into ``actions/``.
"""

from __future__ import annotations

from pipeline.paths import TEMPLATE
from pipeline.stage import DvcStage, Output, StageSpec
from stages.modes.params import ActionsParams, EnrichParams, LabelsParams, ModesParams

MODES = str(TEMPLATE.modes_dir)
ACTIONS = str(TEMPLATE.actions_dir)

STAGES = (
    StageSpec(
        "modes", "discover failure modes with DBSCAN and give them stable keys", "stages.modes.discovery:run",
        section=("modes", ModesParams),
        dvc=(DvcStage(over="placement", params=("modes",), deps=(str(TEMPLATE.features),), outs=(
            Output(f"{MODES}/modes.parquet"),
            Output(f"{MODES}/modes.json", persist=True,
                   note="persist: the previous catalogue stays in place so that a rebuild can match its modes by "
                        "centroid and keep their keys."),
            Output(f"{MODES}/k_distance.csv", kind="plots", plot={"x": "rank_share", "y": "distance", "template": "linear"}),
            Output(f"{MODES}/sweep.csv", kind="plots", plot={"x": "setting", "y": "score", "template": "bar_horizontal"}),
        )),),
    ),
    StageSpec(
        "enrich", "draw extra episodes where the rare modes arise, until every mode has its minimum",
        "stages.modes.enrich:run", section=("enrich", EnrichParams),
        dvc=(DvcStage(over="placement",
                      params=("enrich", "simulate", "features.bounds_tolerance_m", "tasks.{task}",
                              "train.validation_share", "train.split_seed"),
                      deps=(str(TEMPLATE.features), f"{MODES}/modes.parquet", f"{MODES}/modes.json"),
                      outs=(Output(str(TEMPLATE.enriched_dir)),)),),
    ),
    StageSpec(
        "labels", "check the labellers' corrective actions against the modes", "stages.modes.labels:run",
        section=("labels", LabelsParams),
        dvc=(DvcStage(over="placement", params=("labels", "actions.candidates"),
                      deps=(f"{MODES}/modes.json", str(TEMPLATE.labels)), outs=(Output(f"{MODES}/actions.json"),)),),
    ),
    StageSpec(
        "actions", "try the corrective-action primitives on each mode's failures in MuJoCo", "stages.modes.actions:run",
        section=("actions", ActionsParams),
        dvc=(DvcStage(over="placement",
                      params=("actions", "simulate.seed", "simulate.physics", "features.bounds_tolerance_m", "tasks.{task}"),
                      deps=(str(TEMPLATE.episodes_dir), f"{MODES}/modes.parquet", f"{MODES}/modes.json"),
                      outs=(Output(ACTIONS), Output(str(TEMPLATE.actions_plot), kind="plots", plot={
                          "x": "p_success", "y": "mode_primitive", "template": "bar_horizontal"}))),),
    ),
)

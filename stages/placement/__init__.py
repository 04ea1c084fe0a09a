"""Placement stages: simulate perturbed task executions, then judge every placement.

- ``simulate`` (:mod:`stages.placement.simulate`): episodes of a task in MuJoCo, sharded
  over dask, into ``datasets/<task>/episodes/`` (MCAP trajectories, Parquet tables);
- ``features`` (:mod:`stages.placement.features`): the instructor's success rule and the
  outcome features of every judged placement, ``datasets/<task>/features.parquet``.
"""

from __future__ import annotations

from pipeline.paths import TEMPLATE
from pipeline.stage import DvcStage, Output, StageSpec
from stages.placement.params import FeaturesParams, SimulateParams

STAGES = (
    StageSpec(
        "simulate", "simulate perturbed episodes of a task in MuJoCo", "stages.placement.simulate:run",
        section=("simulate", SimulateParams),
        dvc=(
            DvcStage(over="placement", params=("simulate", "tasks.{task}"), deps=("assets/ycb",),
                     outs=(Output(str(TEMPLATE.episodes_dir)),)),
            DvcStage(task="piles", name="simulate_piles", params=("simulate", "tasks.{task}"),
                     outs=(Output(str(TEMPLATE.episodes_dir)),),
                     note="Pile stiction labels (SPEC B): one task, so no foreach."),
        ),
    ),
    StageSpec(
        "features", "outcome features and success of every placement", "stages.placement.features:run",
        section=("features", FeaturesParams),
        dvc=(DvcStage(over="placement", params=("features",), deps=(str(TEMPLATE.episodes_dir),),
                      outs=(Output(str(TEMPLATE.features)),)),),
    ),
)

"""Pile stages: the extraction effort of every object of a pile, from simulation and from perception.

- ``stiction`` (:mod:`stages.piles.stiction`): the wrench graph of a pile at rest, each
  object's stiction manifold, GPIS and extraction vector (:mod:`stages.piles.object_labels`,
  on :mod:`stages.stiction`), checked by a MuJoCo pull test;
- ``pile_perception`` (:mod:`stages.piles.perception`): the same labels from a noisy depth
  image: plane removal, singulation (:mod:`stages.piles.singulation`), estimated masses;
- ``stiction_plots`` (:mod:`stages.piles.plots`): one object's manifold and the bound
  against the pull test's force, as PNG and DVC plots;
- ``unpack`` (:mod:`stages.piles.unpack`): every pile unpacked in MuJoCo by grasp candidate
  selection with proprioceptive probing, and by two baselines (top first, random order).

The piles' episodes come from ``simulate`` on the task ``piles`` (stage ``simulate_piles``
in ``dvc.yaml``).
"""

from __future__ import annotations

from pipeline.paths import TEMPLATE
from pipeline.stage import DvcStage, Output, StageSpec
from stages.piles.params import PilePerceptionParams, StictionParams, StictionPlotsParams
from stages.piles.unpack_params import STRATEGIES, UnpackParams

EPISODES, STICTION = str(TEMPLATE.episodes_dir), str(TEMPLATE.stiction_table)
PLOTS = str(TEMPLATE.plots_dir)
UNPACK = f"{TEMPLATE.dataset}/unpack"

STAGES = (
    StageSpec(
        "stiction", "extraction vectors of pile objects, checked by MuJoCo pull tests", "stages.piles.stiction:run",
        section=("stiction", StictionParams),
        dvc=(DvcStage(task="piles", params=("stiction", "simulate.physics"), deps=(EPISODES,),
                      outs=(Output(STICTION),)),),
    ),
    StageSpec(
        "pile_perception", "stiction labels of pile objects from a noisy depth image", "stages.piles.perception:run",
        section=("pile_perception", PilePerceptionParams),
        dvc=(DvcStage(task="piles", params=("pile_perception", "stiction", "simulate.physics"), deps=(EPISODES, STICTION),
                      outs=(Output(str(TEMPLATE.perception_table)),)),),
    ),
    StageSpec(
        "stiction_plots", "manifold of one pile object and bound against true force (PNG and DVC plots)",
        "stages.piles.plots:run", section=("stiction_plots", StictionPlotsParams),
        dvc=(DvcStage(task="piles", params=("stiction_plots", "stiction", "simulate.physics"), deps=(EPISODES, STICTION),
                      outs=(
                          Output(f"{PLOTS}/manifold.csv", kind="plots",
                                 plot={"template": "scatter", "x": "azimuth_deg", "y": "distance_n"}),
                          Output(f"{PLOTS}/bound_vs_true.csv", kind="plots",
                                 plot={"template": "scatter", "x": "true_force_n", "y": "bound_n"}),
                          Output(f"{PLOTS}/manifold.png", kind="plots"),
                          Output(f"{PLOTS}/bound_vs_true.png", kind="plots"),
                      )),),
    ),
    StageSpec(
        "unpack", "piles unpacked in MuJoCo: grasp selection with probing against top-first and random baselines",
        "stages.piles.unpack:run", section=("unpack", UnpackParams),
        dvc=(DvcStage(task="piles", params=("unpack", "stiction", "simulate.physics"), deps=(EPISODES,),
                      outs=(Output(UNPACK),),
                      top_plots=tuple(Output(f"{UNPACK}/plots/{s}.csv", kind="plots",
                                             plot={"x": "tries", "y": "extracted_mean"}) for s in STRATEGIES)),),
    ),
)

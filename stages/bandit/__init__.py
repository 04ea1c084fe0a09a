"""The obedient multi-armed bandit (SPEC C, thesis ch. 3): operating-mode selection.

- :mod:`stages.bandit.params`: ``BanditParams``, the ``bandit`` section of params.yaml;
- :mod:`stages.bandit.environments`: cost environments (mobility scenarios, excavation
  substrate) with nominal costs, off-nominal costs and an exteroceptive signal;
- :mod:`stages.bandit.policies`: epsilon-greedy OMAB, UCB1 OMAB, PIU and PIU-ED,
  vectorised over runs, and their rollout;
- :mod:`stages.bandit.metrics`: disappointment and the figures summarised from it;
- :mod:`stages.bandit.stage`: stage ``bandit``, into ``datasets/bandit/``.
"""

from __future__ import annotations

from pipeline.paths import BANDIT_DIR
from pipeline.stage import DvcStage, Output, StageSpec
from stages.bandit.params import SCENARIOS, BanditParams

_PLOT = {"x": "step", "y": ["epsilon_greedy", "ucb1", "piu", "piu_ed"]}

STAGES = (
    StageSpec(
        "bandit", "obedient bandit: mode-selection policies on mobility and excavation studies",
        "stages.bandit.stage:run", section=("bandit", BanditParams), needs_task=False,
        dvc=(DvcStage(params=("bandit",), outs=(Output(str(BANDIT_DIR)),), top_plots=(
            *(Output(f"{BANDIT_DIR}/plots/mobility_{s}.csv", kind="plots",
                     plot={**_PLOT, "y_label": "mean disappointment (kJ/m)"}) for s in SCENARIOS),
            Output(f"{BANDIT_DIR}/plots/excavation_crust_then_sand.csv", kind="plots",
                   plot={**_PLOT, "y_label": "mean disappointment (kJ/cm^3)"}),
            Output(f"{BANDIT_DIR}/mobility.png", kind="plots"),
            Output(f"{BANDIT_DIR}/excavation.png", kind="plots"),
        )),),
    ),
)

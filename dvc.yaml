# The pipeline. Every command is `outcome run STAGE --task TASK`; every knob is in params.yaml.
# Paths here mirror pipeline/paths.py (tests/test_dvc_contract.py checks that they agree).
stages:
  simulate:
    foreach:
      - cuboid_placement
    do:
      cmd: outcome run simulate --task ${item}
      deps:
        - pipeline
        - schemas
        - stages/config.py
        - stages/simulate.py
        - stages/trajectory_mcap.py
        - stages/tasks
      params:
        - simulate
        - tasks.${item}
      outs:
        - datasets/${item}/episodes

  features:
    foreach:
      - cuboid_placement
    do:
      cmd: outcome run features --task ${item}
      deps:
        - datasets/${item}/episodes
        - pipeline
        - schemas
        - stages/features.py
        - stages/tasks/placement_features.py
      params:
        - features
      outs:
        - datasets/${item}/features.parquet

  modes:
    foreach:
      - cuboid_placement
    do:
      cmd: outcome run modes --task ${item}
      deps:
        - datasets/${item}/features.parquet
        - stages/modes.py
        - stages/clustering.py
        - stages/mode_keys.py
        - stages/catalogue.py
      params:
        - modes
      outs:
        - datasets/${item}/modes/modes.parquet
        # persist: the previous catalogue stays in place so that a rebuild can match
        # its modes by centroid and keep their keys.
        - datasets/${item}/modes/modes.json:
            persist: true
      plots:
        - datasets/${item}/modes/k_distance.csv:
            x: rank_share
            y: distance
            template: linear
        - datasets/${item}/modes/sweep.csv:
            x: setting
            y: score
            template: bar_horizontal

  labels:
    foreach:
      - cuboid_placement
    do:
      cmd: outcome run labels --task ${item}
      deps:
        - datasets/${item}/modes/modes.json
        - labels/${item}.yaml
        - stages/labels.py
      params:
        - labels
      outs:
        - datasets/${item}/modes/actions.json

  bandit:
    cmd: outcome run bandit
    deps:
      - pipeline
      - schemas/bandit.py
      - stages/bandit
    params:
      - bandit
    outs:
      - datasets/bandit

plots:   # files inside the bandit out folder (listed here, not as stage plots, so outs do not overlap)
  - datasets/bandit/plots/mobility_stationary_optimal.csv:
      x: step
      y: [epsilon_greedy, ucb1, piu, piu_ed]
      y_label: mean disappointment (kJ/m)
  - datasets/bandit/plots/mobility_stationary_suboptimal.csv:
      x: step
      y: [epsilon_greedy, ucb1, piu, piu_ed]
      y_label: mean disappointment (kJ/m)
  - datasets/bandit/plots/mobility_step_to_suboptimal.csv:
      x: step
      y: [epsilon_greedy, ucb1, piu, piu_ed]
      y_label: mean disappointment (kJ/m)
  - datasets/bandit/plots/mobility_step_to_optimal.csv:
      x: step
      y: [epsilon_greedy, ucb1, piu, piu_ed]
      y_label: mean disappointment (kJ/m)
  - datasets/bandit/plots/mobility_drift_to_suboptimal.csv:
      x: step
      y: [epsilon_greedy, ucb1, piu, piu_ed]
      y_label: mean disappointment (kJ/m)
  - datasets/bandit/plots/mobility_drift_to_optimal.csv:
      x: step
      y: [epsilon_greedy, ucb1, piu, piu_ed]
      y_label: mean disappointment (kJ/m)
  - datasets/bandit/plots/excavation_crust_then_sand.csv:
      x: step
      y: [epsilon_greedy, ucb1, piu, piu_ed]
      y_label: mean disappointment (kJ/cm^3)
  - datasets/bandit/mobility.png
  - datasets/bandit/excavation.png

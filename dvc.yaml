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

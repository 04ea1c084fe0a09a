# The pipeline. Every command is `outcome run STAGE --task TASK`; every knob is in params.yaml.
# Paths here mirror pipeline/paths.py (tests/test_dvc_pipeline.py checks that they agree).
vars:
  # Every task that goes simulate -> modes -> depth -> model. piles has stages of its own below.
  - placement_tasks: [cuboid_placement, cuboid_placement_single, clutter_placement, stacking]

stages:
  simulate:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run simulate --task ${item}
      deps:
        - pipeline
        - schemas
        - stages/config.py
        - stages/placement/simulate.py
        - stages/placement/trajectory_mcap.py
        - stages/tasks
        - assets/ycb
      params:
        - simulate
        - tasks.${item}
      outs:
        - datasets/${item}/episodes

  features:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run features --task ${item}
      deps:
        - datasets/${item}/episodes
        - pipeline
        - schemas
        - stages/placement/features.py
        - stages/tasks
      params:
        - features
      outs:
        - datasets/${item}/features.parquet

  modes:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run modes --task ${item}
      deps:
        - datasets/${item}/features.parquet
        - stages/modes/discovery.py
        - stages/modes/clustering.py
        - stages/modes/keys.py
        - stages/modes/catalogue.py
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
    foreach: ${placement_tasks}
    do:
      cmd: outcome run labels --task ${item}
      deps:
        - datasets/${item}/modes/modes.json
        - labels/${item}.yaml
        - stages/modes/labels.py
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

  render:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run render --task ${item}
      deps:
        - datasets/${item}/episodes
        - pipeline
        - schemas/depth.py
        - stages/imaging/render.py
        - stages/imaging/depth_mcap.py
        - stages/depth
        - stages/tasks
        - assets/ycb
      params:
        - render
        - simulate.seed
      outs:
        - datasets/${item}/depth

  preprocess:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run preprocess --task ${item}
      deps:
        - datasets/${item}/depth
        - datasets/${item}/episodes   # the container boxes of the container_distance channel
        - datasets/${item}/features.parquet
        - datasets/${item}/modes/modes.parquet
        - pipeline
        - schemas/depth.py
        - stages/imaging/preprocess.py
        - stages/imaging/depth_mcap.py
        - stages/depth/bitmap.py
        - stages/depth/container_frame.py
        - stages/depth/sobel.py
      params:
        - preprocess
      outs:
        - datasets/${item}/preprocessed

  # The second synthetic test set: the validation episodes from other views, other noise.
  render_robust:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run render_robust --task ${item}
      deps:
        - datasets/${item}/episodes
        - pipeline
        - schemas/depth.py
        - stages/imaging/render.py
        - stages/imaging/robust.py
        - stages/depth
      params:
        - render
        - simulate.seed
        - evaluate.robust_seed
        - train.validation_share
        - train.split_seed
      outs:
        - datasets/${item}/depth_robust

  preprocess_robust:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run preprocess_robust --task ${item}
      deps:
        - datasets/${item}/depth_robust
        - datasets/${item}/episodes
        - datasets/${item}/features.parquet
        - datasets/${item}/modes/modes.parquet
        - stages/imaging/preprocess.py
        - stages/imaging/robust.py
      params:
        - preprocess
      outs:
        - datasets/${item}/preprocessed_robust

  train:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run train --task ${item}
      deps:
        - datasets/${item}/preprocessed
        - datasets/${item}/features.parquet   # train.aux_features
        - stages/learning/train.py
        - stages/models
      params:
        - train.models
        - train.model_kwargs
        - train.channels
        - train.task_channels
        - train.epochs
        - train.task_epochs
        - train.batch_size
        - train.learning_rate
        - train.weight_decay
        - train.patience
        - train.validation_share
        - train.split_seed
        - train.seed
        - train.device
        - train.threads
        - train.class_weighting
        - train.flip_augment
        - train.precision
        - train.compile
        - train.bn_recalibration_images
        - train.channels_last
        - train.aux_features
        - train.aux_weight
        - preprocess
        - render.plane_removal
        - render.intrinsics
      outs:
        - models/${item}/model.pt
      plots:
        - models/${item}/history.csv:
            x: epoch
            y: val_loss

  evaluate:
    foreach: ${placement_tasks}
    do:
      cmd: outcome run evaluate --task ${item}
      deps:
        - models/${item}/model.pt
        - datasets/${item}/preprocessed
        - datasets/${item}/preprocessed_robust
        - stages/learning/evaluate.py
        - stages/models
      params:
        - evaluate.presence_min_pixels
        - evaluate.timing_runs
      outs:
        - models/${item}/MODEL_CARD.md:
            cache: false
      metrics:
        - models/${item}/metrics.json:
            cache: false
      plots:
        - models/${item}/confusion.csv:
            template: confusion
            x: predicted
            y: actual
            cache: false

  # Model variants (params.yaml train.variants): other models of a task, on the same images.
  train_variant:
    foreach: ${train.variants}
    do:
      cmd: outcome run train --task ${item.task} --variant ${key}
      deps:
        - datasets/${item.task}/preprocessed
        - datasets/${item.task}/features.parquet
        - stages/learning/train.py
        - stages/models
      params:
        - train.variants.${key}
        - train.epochs
        - train.task_epochs
        - train.batch_size
        - train.learning_rate
        - train.weight_decay
        - train.patience
        - train.validation_share
        - train.split_seed
        - train.seed
        - train.device
        - train.threads
        - train.class_weighting
        - train.flip_augment
        - train.precision
        - train.compile
        - train.bn_recalibration_images
        - train.channels_last
        - train.aux_features
        - train.aux_weight
        - preprocess
        - render.plane_removal
        - render.intrinsics
      outs:
        - models/${item.task}/variants/${key}/model.pt
      plots:
        - models/${item.task}/variants/${key}/history.csv:
            x: epoch
            y: val_loss

  evaluate_variant:
    foreach: ${train.variants}
    do:
      cmd: outcome run evaluate --task ${item.task} --variant ${key}
      deps:
        - models/${item.task}/variants/${key}/model.pt
        - datasets/${item.task}/preprocessed
        - datasets/${item.task}/preprocessed_robust
        - stages/learning/evaluate.py
        - stages/models
      params:
        - evaluate.presence_min_pixels
        - evaluate.timing_runs
      outs:
        - models/${item.task}/variants/${key}/MODEL_CARD.md:
            cache: false
      metrics:
        - models/${item.task}/variants/${key}/metrics.json:
            cache: false
      plots:
        - models/${item.task}/variants/${key}/confusion.csv:
            template: confusion
            x: predicted
            y: actual
            cache: false

  # Ensembles (params.yaml train.ensembles): a task's trained classifiers, probabilities averaged.
  # dvc.yaml cannot list each ensemble's members, so it depends on all of the task's models.
  ensemble:
    foreach: ${train.ensembles}
    do:
      cmd: outcome run ensemble --task ${item.task} --variant ${key}
      deps:
        - models/${item.task}/model.pt
        - models/${item.task}/variants
        - stages/learning/ensemble.py
        - stages/models
      params:
        - train.ensembles.${key}
      outs:
        - models/${item.task}/ensembles/${key}/model.pt

  evaluate_ensemble:
    foreach: ${train.ensembles}
    do:
      cmd: outcome run evaluate --task ${item.task} --variant ${key}
      deps:
        - models/${item.task}/ensembles/${key}/model.pt
        - datasets/${item.task}/preprocessed
        - datasets/${item.task}/preprocessed_robust
        - stages/learning/evaluate.py
        - stages/models
      params:
        - evaluate.presence_min_pixels
        - evaluate.timing_runs
      outs:
        - models/${item.task}/ensembles/${key}/MODEL_CARD.md:
            cache: false
      metrics:
        - models/${item.task}/ensembles/${key}/metrics.json:
            cache: false
      plots:
        - models/${item.task}/ensembles/${key}/confusion.csv:
            template: confusion
            x: predicted
            y: actual
            cache: false

  # Pile stiction labels (SPEC B): one task, so no foreach.
  simulate_piles:
    cmd: outcome run simulate --task piles
    deps:
      - pipeline
      - schemas/piles.py
      - stages/config.py
      - stages/placement/simulate.py
      - stages/placement/trajectory_mcap.py
      - stages/tasks
    params:
      - simulate
      - tasks.piles
    outs:
      - datasets/piles/episodes

  stiction:
    cmd: outcome run stiction --task piles
    deps:
      - datasets/piles/episodes
      - pipeline
      - schemas/stiction.py
      - stages/stiction
      - stages/piles/stiction.py
      - stages/tasks
    params:
      - stiction
      - simulate.physics
    outs:
      - datasets/piles/stiction.parquet

  pile_perception:
    cmd: outcome run pile_perception --task piles
    deps:
      - datasets/piles/episodes
      - datasets/piles/stiction.parquet
      - pipeline
      - stages/depth
      - stages/piles/perception.py
      - stages/piles/singulation.py
      - stages/stiction
      - stages/piles/stiction.py
    params:
      - pile_perception
      - stiction
      - simulate.physics
    outs:
      - datasets/piles/perception.parquet

  stiction_plots:
    cmd: outcome run stiction_plots --task piles
    deps:
      - datasets/piles/episodes
      - datasets/piles/stiction.parquet
      - stages/stiction
      - stages/piles/plots.py
    params:
      - stiction_plots
      - stiction
      - simulate.physics
    plots:
      - datasets/piles/plots/manifold.csv:
          template: scatter
          x: azimuth_deg
          y: distance_n
      - datasets/piles/plots/bound_vs_true.csv:
          template: scatter
          x: true_force_n
          y: bound_n
      - datasets/piles/plots/manifold.png
      - datasets/piles/plots/bound_vs_true.png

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

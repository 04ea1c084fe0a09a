# outcome-factory parameters: one section per stage, plus one block per task.
# Every key is validated (type and allowed range) before any work starts; an unknown key
# is an error. Override any value without editing this file:
#   outcome run simulate --task cuboid_placement --set tasks.cuboid_placement.episodes=200

simulate:
  seed: 0                    # global seed: episode i of task T draws from SeedSequence(seed, T, i)
  shard_episodes: 250        # episodes per dask task and per MCAP shard (changes no table byte)
  max_failure_share: 0.05    # stop if more episodes than this end diverged / left_world / timeout
  physics:
    timestep_s: 0.005
    integrator: implicitfast
    rest_speed_m_s: 0.02     # an episode ends when every body is slower than this ...
    rest_angular_speed_rad_s: 0.2
    rest_hold_s: 0.1         # ... for this long
    time_limit_s: 8.0        # or at this simulated time, with status 'timeout'
    check_every_steps: 5
    trajectory_hz: 20.0      # pose rate in the MCAP trajectories
    world_half_extent_m: 6.0
    friction: 0.8
    density_kg_m3: 500.0

features:
  bounds_tolerance_m: 0.002  # slack of "entirely inside the container" (MuJoCo contacts are soft)

modes:                       # DBSCAN over the standardised features of the failures (SPEC A4)
  min_samples: [20, 40, 80]
  eps_quantiles: [0.85, 0.9, 0.95]   # eps candidates: quantiles of the k-distance curve
  max_noise_share: 0.1       # clusterings leaving more failures as noise are rejected
  noise_penalty: 1.0         # score = silhouette(non-noise) - noise_penalty * noise share
  silhouette_sample: 4000
  seed: 0
  exemplars: 12              # placements nearest each mode's centroid, for the report
  key_min_difference: 0.5    # a feature names a mode when it differs by this many sd
  match_max_distance: 1.5    # a mode keeps a previous key within this distance (sd)

enrich:                      # extra episodes where the rare modes arise (stages/modes/enrich.py, docs/enrich.md)
  min_images_per_mode: 1000  # training images (judged placements) every mode should reach, nominal plus extra
  min_validation_per_mode: 100
  max_episodes: 5000         # extra episodes per task at most; 0: none
  validation_share: 0.1      # share of the extra episodes held out for validation
  round_episodes: 1000       # extra episodes simulated per round (the proposal is refitted between rounds)
  candidates_per_round: 50000   # candidates screened per round at most (drawn values only, no simulation)
  min_acceptance: 0.01       # floor of a candidate's acceptance: importance weights stay below mean / floor
  strict: false              # true: fail when a mode misses its minimum within max_episodes
  seed: 0                    # the proposal classifier's seed

labels:
  orphans: fail              # a label whose mode no longer exists: fail | warn

actions:                     # corrective-action primitives tried on each mode's failures (issue 27, stages/actions)
  episodes_per_mode: 200     # failed placements drawn per mode (seeded from simulate.seed, stable as the data grows)
  trials: 5                  # trials of each candidate on each drawn placement, independent perturbations
  recommend_tolerance: 0.05  # recommend the cheapest whose Wilson lower bound is within this of the best's
  shard_trials: 100          # trials per dask task
  candidates:                # task -> the primitives it tries
    cuboid_placement: [no_action, push_towards_centre, regrasp_and_place]
    cuboid_placement_single: [no_action, push_towards_centre, regrasp_and_place]
    clutter_placement: [no_action, push_towards_centre, regrasp_and_place, press_down]
    stacking: [no_action, regrasp_and_place, clear_and_restart]   # no push: a box beside a stack cannot be pushed up onto it
  primitives:                # cost_s: a nominal effort figure (planning and motion time, s), not a measurement
    no_action:
      cost_s: 0.0
    push_towards_centre:     # a mocap pad pushes the object towards the container's centre (m, s, rad)
      cost_s: 6.0
      speed_m_s: 0.2
      distance_fraction: 1.0 # push distance as a share of the object's distance to the centre
      approach_gap_m: 0.02
      contact_below_top_m: 0.05
      direction_noise_rad: 0.1
      distance_noise_m: 0.03
      lateral_noise_m: 0.02
      height_noise_m: 0.02
    regrasp_and_place:       # released again above the container with the task's release perturbation
      cost_s: 12.0
      aim_noise_m: 0.05      # sd of the release point about the centre, per axis (stacking: the task's own release)
    clear_and_restart:       # the scene rebuilt as before the release, the object released afresh (stacking)
      cost_s: 60.0
    press_down:              # a mocap pad presses the object's highest point down and inwards, under the rim (m, s, rad)
      cost_s: 4.0
      speed_m_s: 0.1
      inward_angle_rad: 0.3  # press direction from vertical, towards the centre
      below_rim_m: 0.02      # the raised end pressed to this depth under the rim
      approach_gap_m: 0.02
      direction_noise_rad: 0.1
      depth_noise_m: 0.02
      contact_noise_m: 0.02  # sd of the contact point along x and y

tasks:
  cuboid_placement:          # SPEC A1 / thesis sec. 4.2
    episodes: 10000
    nominal_container:       # inner size; inner_x_m is the thesis's nominal width W
      inner_x_m: 0.5
      inner_y_m: 0.5
      height_m: 0.25
      wall_m: 0.02
    container_scale: [0.7, 1.3]      # d_c ~ U([0.7, 1.3]^3)
    ground_half_extent_m: 2.0        # container x, y ~ U[-2, 2] m, yaw ~ U[-pi, pi)
    n_objects: [1, 5]                # n ~ U{1..5}
    object_size_m: [0.1, 0.3]        # d_i ~ U([0.1, 0.3]^3) m
    drop_offset_widths: 2.0          # offset ~ U([-2W, 2W]^2) from the container centre
    orientation_rad: [0.0, 3.141592653589793]   # roll, pitch, yaw ~ U([0, pi]^3)
    release_clearance_m: 0.05
    render:                  # what render does for this task, beside the render section
      viewpoint: {}          # render.viewpoint keys that differ for it
      plane_removal: true    # its frames lose the RANSAC ground plane (SPEC A5)
    preprocess:              # and preprocess
      channels: null         # input channels written; null: preprocess.channels
      bitmap: {}             # preprocess.bitmap keys that differ for it
    train:                   # its own model, models/<task>/
      model: unet_small      # registered model (outcome list): pixel-wise modes, container and background
      model_kwargs: {}       # keyword arguments of the model's builder
      channels: null         # input channels it reads; null: train.channels
      epochs: 6              # null: train.epochs
      aux_features: []       # outcome features its classifiers also regress while training
  cuboid_placement_single:   # one cuboid per episode (a classifier's task); the rest as cuboid_placement's defaults
    episodes: 5000
    n_objects: [1, 1]
    render: {viewpoint: {}, plane_removal: true}
    preprocess: {channels: null, bitmap: {}}
    train:
      model: cnn_small       # one judged cuboid per image: a classifier
      model_kwargs: {}
      channels: null
      epochs: 12             # with the extra episodes of enrich (docs/enrich.md)
      aux_features: []
  clutter_placement:         # SPEC A2 / thesis sec. 4.5: the mustard bottle released into a cluttered YCB bin
    episodes: 5000
    assets_dir: assets/ycb   # YCB object folders (assets/ycb/SOURCES.md); relative: to the project root
    manipuland: 006_mustard_bottle
    clutter_assets: [003_cracker_box, 004_sugar_box, 005_tomato_soup_can, 010_potted_meat_can, 024_bowl, 025_mug,
                     036_wood_block, 061_foam_brick]   # drawn without replacement
    nominal_container:       # the bin_open_box inner size; inner_x_m is W
      inner_x_m: 0.38
      inner_y_m: 0.28
      height_m: 0.14
      wall_m: 0.01
    container_scale: [0.7, 1.3]      # per axis, as SPEC A1
    ground_half_extent_m: 2.0        # bin x, y ~ U[-2, 2] m, yaw ~ U[-pi, pi)
    n_clutter: [2, 5]                # clutter objects ~ U{2..5}, dropped and settled first
    clutter_offset_widths: 0.1       # clutter offset ~ U([-0.1 W, 0.1 W]^2): a heap in the middle
    clutter_release_clearance_m: 0.01
    clutter_settle_s: 1.5            # then the bottle is released whether or not the clutter rests
    drop_offset_widths: 0.4          # bottle offset ~ U([-0.4 W, 0.4 W]^2)
    orientation_rad: [0.0, 3.141592653589793]   # roll, pitch, yaw ~ U([0, pi]^3)
    release_clearance_m: 0.02        # bottle's bounding sphere above the rim and the clutter
    box_primitives: true             # box-shaped clutter collides as its oriented bounding box
    sleep_tolerance_m_s: 0.01        # MuJoCo island sleeping (m/s): settled clutter frozen while the bottle falls; 0 = off
    render:
      viewpoint: {distance_m: [0.7, 1.0], elevation_deg: [60.0, 88.0]}   # the smaller bin, seen closer and from
                                     # above, into it past the clutter (keys of render.viewpoint)
      plane_removal: false
    preprocess:
      channels: [gx, gy, magnitude, change, container_distance]   # change: the height change since the frame
                                     # before the release; container_distance: to the bin's inner box
      bitmap: {}
    train:
      model: cnn_small               # one judged object (the bottle) per image
      model_kwargs: {}
      channels: [gx, gy, magnitude, change, container_distance]
      epochs: 30
      aux_features: []
  stacking:                  # SPEC A3 / thesis sec. 4.6: one more YCB box released onto a settled stack
    episodes: 5000
    assets_dir: assets/ycb   # relative: to the project root
    stack_box_types: [003_cracker_box, 004_sugar_box, 008_pudding_box, 009_gelatin_box, 036_wood_block, 061_foam_brick]
    placed_box_types: [003_cracker_box, 004_sugar_box, 008_pudding_box, 009_gelatin_box, 036_wood_block, 061_foam_brick]
    n_stack: [1, 4]                  # stack members ~ U{1..4}
    face_weights: [0.6, 0.3, 0.1]    # stand on the largest / middle / smallest face
    min_stance_ratio: 0.45           # a member on a face narrower than 0.45 x its height lies flat instead
    ground_half_extent_m: 1.0        # stack base x, y ~ U[-1, 1] m, yaw ~ U[-pi, pi)
    member_offset_fraction: [-0.3, 0.3]   # x the support's top-face half extents, per axis
    member_yaw_rad: [-0.4, 0.4]
    release_offset_fraction: [-1.2, 1.2]  # x the top face's half extents, per axis
    release_yaw_rad: [-0.5, 0.5]
    release_tilt_rad: [-0.3, 0.3]    # roll, pitch
    release_clearance_m: [0.005, 0.05]
    release_down_speed_m_s: [0.0, 0.3]
    release_side_speed_m_s: [0.0, 0.3]
    stack_settle_s: 2.0              # longer: status stack_collapsed
    stack_collapse_m: 0.01
    workspace_m: 0.6                 # the virtual container_* box the camera and crop aim at
    contact_solimp: [0.99, 0.999, 0.001]
    sleep_tolerance_m_s: 0.0         # MuJoCo island sleeping (m/s); 0 = off
    render: {viewpoint: {}, plane_removal: false}
    preprocess:
      channels: [gx, gy, magnitude, depth, change]   # depth: the raw bitmap (SPEC A6's stacking variant)
      bitmap: {}
    train:
      model: cnn_small               # one judged object (the placed box) per image
      model_kwargs: {}
      channels: [gx, gy, magnitude, change]
      epochs: 20
      aux_features: []
  piles:                     # SPEC B / thesis ch. 5: heavy objects dropped one by one into a loose pile
    episodes: 200            # piles
    n_objects: [3, 8]        # n ~ U{3..8}
    shapes: [box, beam, cylinder, pipe, crate]   # each object's shape ~ U(shapes)
    mass_kg: [1.0, 30.0]     # log m ~ U(log 1, log 30) kg, then clipped to keep the density in range
    density_kg_m3: [150.0, 8000.0]   # foam-filled plastic to steel
    mu: [0.3, 0.9]           # per object; MuJoCo gives a contact the larger of its two coefficients
    ground_mu: [0.4, 0.8]    # per pile
    rolling_friction_m: 0.01 # cylinders and pipes (MuJoCo condim 6): without it they roll forever
    pile_radius_m: [0.0, 0.15]       # drop points ~ uniform in a disc of radius R ~ U(...)
    release_clearance_m: 0.02        # each object released this far above the pile so far
    drop_settle_s: 1.0       # longest settle between two drops
    box_size_m: [0.12, 0.35]         # sides ~ U(...)^3
    beam_length_m: [0.5, 0.9]
    beam_section_m: [0.06, 0.12]
    cylinder_radius_m: [0.05, 0.14]
    cylinder_length_m: [0.12, 0.5]
    pipe_radius_m: [0.07, 0.15]      # outer radius; 10 box staves
    pipe_length_m: [0.3, 0.8]
    pipe_wall_m: [0.02, 0.035]
    crate_size_m: [0.25, 0.45]       # open-topped: floor and four walls
    crate_height_m: [0.15, 0.3]
    crate_wall_m: [0.02, 0.03]
    max_wall_share: 0.3      # a wall is at most this share of the outer size

bandit:                      # SPEC C / thesis ch. 3: obedient multi-armed bandit studies
  seed: 0                    # root seed; each study, scenario and stream is spawned from it
  runs: 1000                 # independent runs per scenario (thesis: >= 1000)
  psi: 0.56                  # PIU-ED deadband on phi_Delta (thesis)
  signal_scale: 0.056        # phi_Delta = scale * ||phi(t+1) - phi(t)||, RGB units (thesis)
  confidence: 0.95           # level of the bands and intervals of the mean over runs
  mobility:                  # thesis sec. 3.6, fig. 3.6 (RoboSimian); costs in kJ/m
    steps: 500
    epsilon: 0.1
    alpha: 0.1
    preference_lambda: 7.0   # lambda, kJ/m
    nominal_costs: {driving: 15.0, inchworming: 25.0, sculling: 32.5, wheel_walking: 50.0}
    preferred: driving
    noise_cv: 0.5            # deviation ~ mean * Gamma(k, 1/k), k = 1 / cv^2
    signal_noise: 2.0        # terrain-colour noise, RGB sd per channel
    # mean off-nominal deviation per mode (kJ/m) where driving is optimal / is not (slip)
    deviation_optimal: {driving: 1.0, inchworming: 2.0, sculling: 3.0, wheel_walking: 4.0}
    deviation_suboptimal: {driving: 15.0, inchworming: 2.0, sculling: 3.0, wheel_walking: 4.0}
    change_step: 150         # step change at t = 150; drift from 150 ...
    drift_end_step: 300      # ... to 300
    scenarios: [stationary_optimal, stationary_suboptimal, step_to_suboptimal, step_to_optimal,
                drift_to_suboptimal, drift_to_optimal]
    signal_rgb_optimal: [186.3, 175.0, 130.7]       # terrain colour (thesis fig. 3.8 ROI)
    signal_rgb_suboptimal: [175.388, 164.088, 119.788]  # 18.9 away (the fig. 3.11 jump)
    slope_window: 100        # final steps of the slope
    adaptation_share: 0.25   # adapted: a quarter of the recoverable gap recovered ...
    adaptation_min_gap: 2.0  # ... once the gap is at least this (kJ/m) ...
    adaptation_window: 10    # ... in a trailing mean over this many steps
  excavation:                # thesis sec. 3.7 (SURROGATE multi-tool); costs in kJ/cm^3
    steps: 8
    epsilon: 0.1
    alpha: 0.1
    preference_lambda: 0.05  # lambda, kJ/cm^3
    nominal_costs: {sweeping: 0.025, raking: 0.05, chomping: 0.1}
    preferred: raking
    noise_cv: 0.0            # scripted, deterministic substrate (the thesis's single run)
    signal_noise: 0.0
    crust_costs: {sweeping: 1.0, raking: 1.31, chomping: 0.6}     # mean cost on the crust
    sand_costs: {sweeping: 0.027, raking: 0.052, chomping: 0.11}  # mean cost in the sand below
    crust_breakers: [chomping]                 # only chomping breaks the crust
    crust_rgb: [250.6, 252.2, 252.6]           # ROI colour before the break (fig. 3.11 left)
    sand_rgb: [240.1, 241.4, 241.1]            # and after (fig. 3.11 right)
    sequence_length: 4       # leading modes compared with thesis figs. 3.10 and 3.13

render:                      # synthetic Kinect v1 depth of every 'ok' episode's final scene (SPEC A5)
  shard_episodes: 100        # episodes per shard: one frames-NNNNN.parquet + .mcap each
  seed: 0                    # camera + sensor streams; another value: other views and noise, same episodes
  intrinsics:                # Kinect v1 depth camera; cx, cy left out: the image centre
    width: 640
    height: 480
    fx: 580.0
    fy: 580.0
  viewpoint:                 # per episode, from episode_rng(seed, "<task>.camera", episode)
    distance_m: [1.0, 1.6]   # from the look-at point (container centre at mid-height)
    elevation_deg: [45.0, 75.0]    # above the horizontal (90 = straight down)
    azimuth_deg: [-180.0, 180.0]   # about world z, from the container's x axis
    target_jitter_m: 0.05    # look-at point + U([-j, j]^3)
  kinect:                    # sensor model (stages/depth/kinect.py): every effect switchable
    projector_shadow: true
    disparity_noise: true
    quantise_disparity: true
    regional_field: true
    lateral_jitter: true
    edge_dropout: true
    thin_dropout: true
    range_limits: true
    grazing_limit: true
    baseline_m: 0.075        # projector-camera baseline (Khoshelham & Elberink 2012)
    disparity_focal_px: 580.0
    subpixel_step_px: 0.125  # 1/8 px disparity steps (Konolige & Mihelich)
    sigma_z0_m: 0.0012       # Nguyen et al. 2012: sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 m
    sigma_z_quad_m: 0.0019
    sigma_z_ref_m: 0.4
    min_white_fraction: 0.25
    regional_sigma_px: 0.04  # low-frequency regional field, disparity px
    regional_cell_px: 32
    lateral_sigma_px: 0.75
    edge_window_px: 5
    edge_threshold_px: 1.0
    edge_dropout_prob: 0.5
    thin_window_px: 5
    thin_threshold_px: 1.0
    thin_dropout_prob: 0.8
    min_range_m: 0.5
    max_range_m: 6.0
    max_incidence_deg: 75.0
  randomise:                 # the sensor drawn anew for every training episode (stages/imaging/measurement.py)
    enabled: true
    sigma_scale: [0.6, 1.8]          # x the Kinect model's axial noise (sigma_z0_m, sigma_z_quad_m)
    regional_sigma_px: [0.0, 0.08]   # its low-frequency regional field, disparity px
    lateral_sigma_px: [0.4, 1.2]     # its lateral jitter, px
    dropout_prob: [0.3, 0.8]         # its edge dropout; thin-structure dropout 1.6 x this, at most 1
    calibration_scale_share: 0.03    # each frame's depth x U[1 - s, 1 + s], the two frames of a view apart
    calibration_offset_m: 0.01       # and + U[-o, o], metres
    camera_motion_translation_m: 0.015   # the frame before taken up to this far off along each world axis, metres
    camera_motion_rotation_deg: 1.5  # and turned up to this about each camera axis, degrees
    occluder_prob: 0.5               # share of frames before with the gripper and arm in view
    gripper_side_m: [0.06, 0.14]     # each side of the gripper box, metres
    arm_width_m: [0.05, 0.1]         # the arm link's square section, metres
    arm_length_m: [0.2, 0.8]         # the forearm's length from the wrist, metres
  plane_removal:             # RANSAC ground plane (SPEC A5), for the tasks whose tasks.<task>.render.plane_removal is on
    enabled: true
    distance_threshold_m: 0.012  # below the container's 2 cm floor, above the noise near it
    ransac_n: 3
    iterations: 100          # the ground is most of a frame: 100 hypotheses suffice, then LS refits
    seed: 0
    max_fit_points: 3000
    refine_iterations: 3
  raycast_step_px: 3         # coarse rays every 3 px, exact rays at edges (stages/depth/raycast.py)
  raycaster: embree          # boxes and meshes as triangles through Open3D's Embree (MuJoCo's hits, faster);
                             # mujoco: mj_multiRay. Scenes with curved primitives always use mujoco
  max_depth_m: 10.0          # ideal depth beyond this = nothing hit
  min_valid_pixels: 500      # fewer measured pixels: frame flagged 'sees_nothing'
  point_cloud_stride_px: 4   # MCAP point cloud of every 4th pixel; 0 = none

preprocess:                  # network inputs and targets (SPEC A5, A6)
  bitmap:
    bit_depth: 8             # B: heights -> intensities 0 .. 2^B - 1
    z_range_m: [0.0, 0.6]    # tabletop-frame height mapped to 0 .. 2^B - 1 (clipped)
    crop_margin: 0.15        # crop = container box + 15 % of its size on each side
    output_px: [128, 128]    # network input (height, width)
  channels: [gx, gy, magnitude]   # input channels written for a task that names none (stages/depth/sobel.py)
  heights: plane             # plane: above the ground plane fitted in each frame; pose: from the camera's known pose
  plane_fit:                 # that fit, where a frame has no fitted plane of its own (stages/depth/planes.py)
    enabled: true
    distance_threshold_m: 0.012
    ransac_n: 3
    iterations: 50
    seed: 0
    max_fit_points: 1000
    refine_iterations: 3
  plane_fit_stride_px: 4     # fitted on every 4th pixel of each row and column
  register_before: ecc       # ecc: the frame before aligned to the frame after before the change channel; none
  randomise:                 # what the preprocessing believes of each training frame, drawn off the truth
    enabled: true
    container_position_m: 0.015   # the container pose for the crop and container_distance: up to this off in x, y (m)
    container_yaw_deg: 3.0        # and in yaw (degrees)
    focal_share: 0.02             # the intrinsics it back-projects with: fx, fy x U[1 - f, 1 + f]
    principal_px: 5.0             # cx, cy + U[-c, c], pixels

train:                       # how every outcome model trains (a task's own model: tasks.<task>.train)
  channels: [gx, gy, magnitude]    # input channels of a task's model that names none (SPEC A6: Sobel)
  variants:                  # more models of a task, trained and scored alike: models/<task>/variants/<name>/
    # the thesis's classifier family (resnet_slim; outcome list shows the registry), on fewer epochs
    clutter_placement_resnet: {task: clutter_placement, model: resnet_slim, channels: [gx, gy, magnitude, change, container_distance], epochs: 6}
    stacking_resnet: {task: stacking, model: resnet_slim, channels: [gx, gy, magnitude, change], epochs: 6}
    stacking_raw_depth: {task: stacking, model: cnn_small, channels: [gx, gy, depth, change], epochs: 12}   # SPEC A6's variant
  ensembles:                 # trained classifiers of a task averaged into one: models/<task>/ensembles/<name>/
    stacking_ensemble: {task: stacking, members: [stacking, stacking_raw_depth, stacking_resnet]}
  epochs: 12                 # of a task's models unless tasks.<task>.train.epochs says otherwise
  batch_size: 64
  learning_rate: 0.002       # one-cycle schedule's peak (AdamW)
  weight_decay: 0.0001
  patience: 5                # epochs without a better validation loss before stopping
  aux_weight: 1.0            # weight of the auxiliary regression loss (tasks.<task>.train.aux_features)
  validation_share: 0.05     # SPEC A7: 95 % train / 5 % validation, by episode
  split_seed: 0
  seed: 0                    # initial weights, shuffling and augmentation
  device: auto               # auto: CUDA when present, else CPU
  threads: 0                 # torch CPU threads; 0 = one per core
  class_weighting: sqrt_balanced   # none | sqrt_balanced: loss weights 1 / sqrt(class share)
  flip_augment: true         # mirror images left-right (gx changes sign)
  precision: auto            # auto: bf16 autocast where the CPU/GPU has native bf16, else fp32
  compile: auto              # auto: torch.compile the models registered as faster so, on a CPU with g++
  bn_recalibration_images: 512   # batch-norm statistics recomputed from this many training images before each validation
  channels_last: auto        # NHWC memory layout while training; auto: the models registered as faster so, fp32 on a CPU

evaluate:
  presence_min_pixels: 20    # a predicted mode counts as present from this many pixels
  timing_runs: 50            # single-image CPU inferences timed (median reported)
  robust_seed: 1             # render.seed of the second synthetic test set
  shifts:                    # the robustness suite (stages/depth/shifts.py: magnitudes and their grounds);
                             # every model is scored on the validation episodes through each family
    calibration: {kind: calibration, scale_share: 0.02, offset_m: 0.005}     # per frame, before and after apart
    khoshelham_elberink: {kind: noise, recipe: khoshelham_elberink}          # another structured-light model
    fankhauser_tof: {kind: noise, recipe: fankhauser_tof}                    # a time-of-flight sensor (Kinect v2)
    camera_motion: {kind: camera_motion, translation_m: 0.01, rotation_deg: 1.0}   # the frame before from elsewhere
    arm_in_view: {kind: occluder}                                            # gripper and arm in the frame before
    container_pose: {kind: container_pose, position_m: 0.01, yaw_deg: 2.0}   # the bin pose from an estimate
    intrinsics: {kind: intrinsics, focal_share: 0.02, principal_px: 5.0}     # uncalibrated focal length, centre

stiction:                    # SPEC B: extraction vector of every pile object, checked by a MuJoCo pull test
  seed: 0                    # pile e perturbs from SeedSequence(seed, "<task>.stiction", e)
  shard_piles: 10            # piles per dask task (changes no table byte)
  directions: 32             # Fibonacci extraction directions of the manifold
  repeats: 1                 # perturbed samples per direction
  sigma_mass: 0.1            # relative std of every mass and load (thesis fig. 5.6)
  sigma_mu: 0.05             # std of every friction coefficient
  sigma_angle_rad: 0.05      # std of every contact normal's tilt
  sharing: lever             # a load with several supports: lever | equal | full (stages/stiction/graph.py)
  side_tolerance: 0.05       # |n_z| below this: a side contact, the higher COM rests on the lower
  near_contact_m: 0.01       # pairs this close (not touching) are graph edges too: a pull meets them
  bound_sigmas: 2.0          # bound = extraction force + 2 std
  gpis:                      # GP implicit surface over the perturbed samples
    length_scale: 1.2        # RBF length, units of the median sample distance
    noise: 0.2               # potential variance at the samples: fit the mean, not the scatter
    offset: 0.5
    optimize: false
    refine: local            # closest point: sample rays, then two rings about the best (nelder-mead | none)
  grasp:                     # W_g^c at the top grasp (stages/piles/object_labels.py: top_grasp)
    max_force_n: 150.0
    max_torque_nm: 15.0
  pull:                      # ground truth (stages/tasks/piles/pull.py)
    hold_s: 0.5              # each force level held this long from rest
    threshold_m: 0.005       # COM displacement that counts as moved
    tolerance: 0.01          # final force bracket, relative
    max_factor: 4.0          # forces tried: start (the bound) / 64 .. start * 4
    min_factor: 0.015625
  wrist:                     # the pull again through a wrist sensor, read with appendix A (stages/tasks/piles/wrist.py)
    rate_hz: 250.0           # sensor sampling and control rate (thesis A.2)
    alpha: 0.01              # exponential smoothing factor at that rate (thesis A.2)
    offset_m: 0.15           # sensor origin from the object's COM along the pull
    ee_mass_kg: 1.0          # end effector distal to the sensor
    ee_com_m: 0.05           # its COM from the sensor towards the object
    force_noise_n: 0.2       # white noise std per sample
    torque_noise_nm: 0.01
    force_bias_n: 2.0        # bias per axis, uniform within +-this, one draw per pull
    torque_bias_nm: 0.1
    tare_s: 0.2              # no-pull window the tare averages
    ramp_s: 10.0             # the pull ramps from 0 to ramp_factor x the pull test's force over this
    ramp_factor: 2.0

pile_perception:             # SPEC B: the same labels from a noisy depth image, as a robot would
  seed: 0                    # camera pose and sensor noise from SeedSequence(seed, "<task>.perception", e)
  shard_piles: 10
  width_px: 320              # Kinect v1 field of view at half resolution (f = 290 px)
  height_px: 240
  distance_m: [1.3, 1.8]     # camera from the pile centre
  elevation_deg: [50.0, 80.0]
  azimuth_deg: [-180.0, 180.0]
  plane_threshold_m: 0.015   # RANSAC ground plane: points this close are ground
  voxel_m: 0.012             # singulation voxel grid
  cluster_eps_m: 0.03        # DBSCAN radius (Open3D)
  min_points: 60             # voxels a candidate needs
  concave_tolerance: 0.15    # LCCP-like split at concave creases
  density_kg_m3: 600.0       # assumed: mass = convex hull volume x density
  assumed_mu: 0.5            # assumed at every contact
  adjacency_m: 0.03          # candidates this close touch
  ground_contact_m: 0.03     # a candidate this close to the plane stands on it
  sigma_mass: 0.3            # perception is less sure than the simulation truth
  sigma_mu: 0.15
  sigma_angle_rad: 0.15

stiction_plots:              # one object's manifold (PNG, DVC plot) and bound against true force
  episode: -1                # -1: the first pile's object with the most loads
  object: -1
  directions: 400
  cap_factor: 3.0            # never-moving directions drawn at 3 x the median distance

unpack:                      # issue 29: unpack every pile; grasp limits, GPIS and bound from the stiction section
  seed: 0                    # strategy s on pile e draws from SeedSequence(seed, "<task>.unpack.<s>", e)
  shard_piles: 10            # piles per dask task (changes no table byte)
  strategies: [planner, top_first, random]  # planner: grasp selection + probing; baselines straight up
  max_probes: 5              # failed tries on one object before it is immovable (until the pile changes)
  max_tries: 60              # tries per pile and strategy at most
  settle_s: 1.0              # the pile settles at most this long after each extraction (s)
  rest_speed_m_s: 0.001      # ... and stops earlier once every body is slower than this
  repeat_deg: 10.0           # a proposal within 10 deg of a failed try, with no more force, is not tried
  probe_margin: 0.05         # a failed try's GPIS sample sits 5 % beyond the force it exerted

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

labels:
  orphans: fail              # a label whose mode no longer exists: fail | warn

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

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

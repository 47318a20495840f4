# The batched simulation (footsteps/envs/config.py: EnvConfig).
num_envs: 64
backend: mujoco         # mujoco (CPU threads) | warp (MuJoCo Warp, on the run's device)
physics_timestep: 0.005
control_timestep: 0.03
num_threads: 0          # 0: one physics thread per core
action_bounds: clip     # clip | error
stand_pose: auto        # auto | mocap | solved
foot_force: touch       # grf reward's foot force: touch (the thesis's sensors, forefoot only) | contact (all foot-ground contacts)
orientation_frame: world  # orientation input: world (dm_control's) | spawn (relative to the spawn heading)
randomization:          # thesis Table 5.3
  spawn_xy: 2.5
  spawn_yaw: 3.141592653589793
  joint_fraction: 0.02
  initial_phase: [0.0, 0.5]
  joint_offset: 0.0     # beyond the thesis, off at 0: +- rad added to every joint at reset
  joint_velocity: 0.0   # +- rad/s initial joint velocities
  push_force: 0.0       # random horizontal root pushes up to this many N; 0: none
  push_duration: 0.2    # s each push lasts
  push_interval: [2.0, 4.0]  # s between pushes, uniform
termination:             # footsteps/envs/config.py: TerminationConfig
  min_root_height: 0.6
  self_collision: true    # false: thesis section 8.1's height-only variant
  self_collision_after_frames: 0      # self-collision ends episodes only from this many frames on
  self_collision_min_tree_distance: 1 # body pairs at least this far apart in the tree; 1: all
  max_steps: 800
  max_tilt: null          # rad: the root tilted more than this from upright ends an episode; null: off

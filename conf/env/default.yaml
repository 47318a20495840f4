# The batched simulation (footsteps/envs/config.py: EnvConfig).
num_envs: 64
backend: mujoco         # mujoco (CPU threads) | warp (MuJoCo Warp, on the run's device)
physics_timestep: 0.005
control_timestep: 0.03
num_threads: 0          # 0: one physics thread per core
action_bounds: clip     # clip | error
stand_pose: auto        # auto | mocap | solved
randomization:          # thesis Table 5.3
  spawn_xy: 2.5
  spawn_yaw: 3.141592653589793
  joint_fraction: 0.02
  initial_phase: [0.0, 0.5]
termination:             # footsteps/envs/config.py: TerminationConfig
  min_root_height: 0.6
  self_collision: true    # false: thesis section 8.1's height-only variant
  self_collision_after_frames: 0      # self-collision ends episodes only from this many frames on
  self_collision_min_tree_distance: 1 # body pairs at least this far apart in the tree; 1: all
  max_steps: 800

# Footstep plans, phase clock, target advancement and the curricula (stairs, stride, modes).
planner:
  mode_probs: {standing: 0.05, forward: 0.3, backward: 0.2, lateral: 0.3, curved: 0.15}
  step_length: 0.3
  backward_step_length: 0.1
  lateral_step_length: 0.4
  step_width: 0.15
  num_steps: 20
  curve_max_turn: 1.5707963267948966
  curve_step_length: 0.25
  stair_width: 1.0
  platform_length: 1.0
phase:
  swing_duration: 0.75
  stance_duration: 0.35
  shrink: 0.1
targets:
  radius: 0.2
  dwell_time: 0.75
stairs_curriculum:    # thesis section 5.6
  start_frames: 30000000
  end_frames: 80000000
  max_height: 0.1
stride_curriculum:    # short strides first: every flat plan's step lengths x start_scale, up to x1 (footsteps/task/curriculum.py)
  start_scale: 1.0    # 1: off (the thesis)
  start_frames: 0     # start_scale until here
  end_frames: 0       # the planner's own step lengths from here on
mode_curriculum:      # mode_probs over training; no stages: planner.mode_probs throughout
  stages: []          # e.g. [{frames: 0, mode_probs: {standing: 1}}, {frames: 2000000, mode_probs: {standing: 0.5, forward: 0.5}}]
balance_assist:       # a pelvis spring towards the feet, faded out (footsteps/task/balance_assist.py)
  stiffness: 0.0      # N/m of centre-of-mass lean; 0 with damping 0: off
  damping: 0.0        # N s/m of horizontal pelvis velocity
  hold_frames: 0      # full strength until here
  end_frames: 0       # zero from here on
  schedule: frames    # frames: hold, then linear to 0 | success: lowered by `step` each time episodes reach success_length
  success_length: 600 # success: the mean episode length [steps] at the current scale that lowers it
  step: 0.05          # success: how much each success lowers the scale
  min_episodes: 32    # success: ended episodes that mean is taken over

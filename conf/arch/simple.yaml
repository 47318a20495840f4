# @package _global_
# No decoder: the policy outputs the 56 joint targets directly (thesis section 6.1).
arch:
  name: simple
  init_std: 0.5      # MoCapAct's no_low_level transfer setting
  action_bound: 1.0  # joint targets in [-1, 1]
  action_offset: zero  # joint target = offset + scale * action; stand: a zero action holds the stand pose
  action_scale: 1.0
decoder:
  name: null

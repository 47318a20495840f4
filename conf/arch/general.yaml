# @package _global_
# High-level policy + MoCapAct decoder trained on the full dataset (thesis section 6.3).
arch:
  name: general
  init_std: 2.5
  action_bound: 3.0
  action_offset: zero  # latents: no offset or scale (they apply to joint targets)
  action_scale: 1.0
decoder:
  name: general

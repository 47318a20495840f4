# @package _global_
# High-level policy + MoCapAct decoder trained on the locomotion subset (thesis section 6.2).
# decoder.checkpoint=PATH uses a local file instead of the released one.
arch:
  name: locomotion
  init_std: 2.5      # thesis Table 7.1
  action_bound: 3.0
  action_offset: zero  # latents: no offset or scale (they apply to joint targets)
  action_scale: 1.0
decoder:
  name: locomotion

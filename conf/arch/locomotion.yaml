# High-level policy + MoCapAct decoder trained on the locomotion subset (thesis section 6.2).
name: locomotion
decoder:
  name: locomotion
  checkpoint: null   # decoder.checkpoint=PATH uses a local file instead of the release
  max_latent: 3.0
init_std: 2.5        # thesis Table 7.1
action_bound: 3.0

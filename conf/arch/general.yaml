# High-level policy + MoCapAct decoder trained on the full dataset (thesis section 6.3).
name: general
decoder:
  name: general
  checkpoint: null
  max_latent: 3.0
init_std: 2.5
action_bound: 3.0

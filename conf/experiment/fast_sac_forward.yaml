# @package _global_
# SAC on forward plans from the first frame (docs/learning.md, tenth session): experiment=fast_sac
# with forward plans 0.8 / standing 0.2, gamma 0.98 (a fall 40 steps ahead still counts) and the
# target entropy at -14 (more exploration than fast_sac's -28). Seed 0 reached 3.94 footsteps per
# deterministic forward episode at 600K frames, where standing first and fine-tuning had 1.94 at 2M.
defaults:
  - fast_sac
  - _self_

experiment: fast_sac_forward
algo:
  gamma: 0.98
  target_entropy: -14.0
task:
  planner:
    mode_probs: {standing: 0.2, forward: 0.8, backward: 0.0, lateral: 0.0, curved: 0.0}
reward:
  terms:
    balance: {weight: 0.0}   # fast_sac's standing aid, not measured on walking plans (its centre is the soles' midpoint)

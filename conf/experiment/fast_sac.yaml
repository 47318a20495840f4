# @package _global_
# SAC on a CPU budget (footsteps/learners/sac/; docs/learning.md): arch=simple around the stand
# pose as experiment=fast, a LayerNorm twin critic (algo=sac's own; algo=crossq on top is
# experiment=fast_crossq), 0.25 gradient steps per frame at batch 256
# (about 21-24 ms each on one core: ~140 frames/s end to end on 2 cores), a small initial
# temperature for rewards of ~0.7 per step, and the target entropy at half the action dims
# (SimBa's settings), and gamma 0.95: at 0.99 the critics overestimated 3-3.6x and the policy
# got worse than the stand pose (docs/learning.md, fifth session).
defaults:
  - override /algo: sac

experiment: fast_sac
arch:
  action_offset: stand   # a zero action holds the stand pose
  action_scale: 0.5
  init_std: 0.15         # the actor's initial spread, in the tanh's units of the box
algo:
  frames_per_batch: 1024   # 16 steps of 64 envs between updates
  utd_ratio: 0.25
  batch_size: 256
  warmup_frames: 10240
  gamma: 0.95             # MoCapAct's experts' horizon: Q(s0) 13.9 against a return of 13.1-14.5
  init_alpha: 0.01
  target_entropy: -28.0    # -action_dim / 2 for arch=simple's 56 joints
torch_threads: 1           # measured: 2 threads were no faster quiet and 7-10x slower loaded
checkpoint_every: 50       # 51K frames: each checkpoint rewrites the replay buffer's valid part
env:
  termination:
    self_collision: false   # as experiment=fast: only the root-to-feet height ends an episode
reward:
  terms:
    # The capture point over the feet (footsteps/rewards/terms.py, not in the thesis): standing,
    # 444 and 209 steps evaluated at 100K frames on seeds 0 and 1, against 91 and 69 without it
    # (docs/learning.md, fifteenth session).
    balance: {weight: 0.3}
eval:
  # Deterministic evaluations into eval/ and checkpoints/best.pt: SAC's evaluated policy swings
  # between neighbouring checkpoints, so the best one is kept.
  every: 100000

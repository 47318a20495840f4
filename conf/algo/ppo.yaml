# PPO (thesis Table 7.1): footsteps/learners/ppo/.
defaults:
  - ppo_schema
  - _self_

name: ppo
total_frames: 100000000
frames_per_batch: 57600
epochs: 4
minibatch_size: 9600
clip_epsilon: 0.2
target_kl: 0.3
max_grad_norm: 1.0
gae_lambda: 0.95
gamma: 0.99
entropy_coef: 0.0
critic_coef: 0.5
mirror_coef: 0.0       # mirror-symmetry loss weight (Yu et al. 2018, footsteps/learners/mirror.py); 0: off
lr: 1.0e-4
# Also algo.lr_schedule (fixed | kl_adaptive), algo.desired_kl (0.01), algo.kl_stop_scope (all | policy)
# and algo.ortho_init (true):
# their defaults live in footsteps/config.py, so runs saved before they existed resume unchanged.
normalize_observations: true
normalize_rewards: true
hidden_sizes: [1024, 1024, 1024]
activation: tanh

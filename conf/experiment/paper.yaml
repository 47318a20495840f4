# @package _global_
# Thesis Table 7.1 at full scale: 100e6 frames, curriculum 30e6 to 80e6.
experiment: paper
algo:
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
  lr: 1.0e-4
  normalize_observations: true
  normalize_rewards: true
  hidden_sizes: [1024, 1024, 1024]
  activation: tanh
task:
  curriculum:
    start_frames: 30000000
    end_frames: 80000000
env:
  num_envs: 64
  termination:
    max_steps: 800

# Soft actor-critic on a replay buffer (footsteps/learners/sac/); variant=crossq: Bhatt et al.
# 2024, no target critics and batch renormalization in the critic (set critic_type=batchrenorm).
defaults:
  - sac_schema
  - _self_

name: sac
variant: sac             # sac | crossq
total_frames: 1000000
frames_per_batch: 1024   # collected between two updates (a multiple of env.num_envs)
utd_ratio: 0.25          # gradient steps per collected frame
batch_size: 256
buffer_size: 1000000
warmup_frames: 10000     # collected before the first gradient step
gamma: 0.99
tau: 0.005
actor_lr: 3.0e-4
critic_lr: 3.0e-4
alpha_lr: 3.0e-4
init_alpha: 1.0
fixed_alpha: false
target_entropy: auto     # auto: -action_dim
policy_delay: 1
critic_type: layernorm   # mlp | layernorm | simba | batchrenorm
critic_hidden_sizes: [256, 256]
num_critics: 2
max_grad_norm: null
reward_scale: 1.0
compile: false
fused_adam: true         # measured: part of the fastest update here (benchmarks/README.md)
critic_vmap: false       # a plain loop over the critics (learners/sac/critic_loop.py): faster than torch.vmap for 2 critics on CPU (benchmarks/README.md)
adam_beta1: 0.9          # CrossQ's paper: 0.5
renorm_momentum: 0.01    # critic_type=batchrenorm (CrossQ): running statistics' momentum
renorm_warmup_steps: 100000  # batchrenorm: plain batch norm for this many gradient steps first
mirror_coef: 0.0
normalize_observations: true
hidden_sizes: [256, 256]
activation: relu

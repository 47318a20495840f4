# @package _global_
# experiment=smoke for algo=sac: the same toy sizes (a few thousand frames in well under a
# minute), with a replay buffer, warm-up and networks to match.
defaults:
  - override /algo: sac

experiment: smoke_sac
algo:
  total_frames: 2048
  frames_per_batch: 512
  warmup_frames: 512
  utd_ratio: 0.0625      # 32 gradient steps per batch
  batch_size: 64
  buffer_size: 4096
  hidden_sizes: [64, 64]
  critic_hidden_sizes: [64, 64]
task:
  stairs_curriculum: # compressed so the stairs code runs too
    start_frames: 512
    end_frames: 1536
env:
  num_envs: 8
  termination:
    max_steps: 100
checkpoint_every: 1
logger:
  video_every: 0   # no evaluation videos during training

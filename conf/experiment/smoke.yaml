# @package _global_
# The same code at toy sizes: a few thousand frames in well under a minute.
experiment: smoke
algo:
  total_frames: 2048
  frames_per_batch: 512
  epochs: 2
  minibatch_size: 256
  hidden_sizes: [64, 64]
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

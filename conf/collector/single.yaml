# One batched env in the training process.
name: single
backend: direct
num_workers: 1

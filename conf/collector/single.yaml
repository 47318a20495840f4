# One batched env in the training process.
name: single
backend: single
num_workers: 1

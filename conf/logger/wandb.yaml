# Weights & Biases; offline unless WANDB_MODE (or logger.mode) says online.
backend: wandb
project: footsteps
group: null
mode: null

# Weights & Biases; offline unless WANDB_MODE (or logger.mode) says online. logger.project,
# group, entity, tags and mode are the schema's (footsteps/config.py: LoggerConfig).
backend: wandb

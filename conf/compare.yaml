# python -m footsteps.compare runs=[A,B,...] | sweep=MULTIRUN_DIR (footsteps/evaluation/schema.py).
defaults:
  - compare_schema
  - override hydra/job_logging: stdout
  - _self_

# The values are the schema's (CompareConfig): runs with no <run>/eval/metrics.json are
# evaluated first with its `evaluate` settings (no video, no wandb), e.g. evaluate.episodes=10.

hydra:
  output_subdir: null
  run:
    dir: .
  job:
    chdir: false

# python -m footsteps.compare runs=[A,B,...] | sweep=MULTIRUN_DIR (footsteps/evaluation/schema.py).
defaults:
  - compare_schema
  - override hydra/job_logging: stdout
  - _self_

runs: []
sweep: null
# Runs with no <run>/eval/metrics.json are evaluated with these settings first.
evaluate:
  run: ""
  episodes: 5
  video: false
  wandb: false

hydra:
  output_subdir: null
  run:
    dir: .
  job:
    chdir: false

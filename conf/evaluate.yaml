# python -m footsteps.evaluate run=PATH: evaluate a trained run (footsteps/evaluation/schema.py).
defaults:
  - evaluate_schema
  - override hydra/job_logging: stdout
  - _self_

# The values are the schema's (EvaluateConfig); run= is required.

# Outputs go to out_dir (default <run>/eval); Hydra itself writes nothing.
hydra:
  output_subdir: null
  run:
    dir: .
  job:
    chdir: false

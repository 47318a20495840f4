# footsteps: train a high-level PPO policy to follow footstep plans.
# Every key is typed by footsteps/config.py (config_schema): typos fail at start.
defaults:
  - config_schema
  - arch: simple
  - env: default
  - task: default
  - reward: thesis
  - algo: ppo
  - collector: single
  - logger: wandb
  - experiment: paper
  - _self_

hydra:
  run:
    dir: runs/${arch.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [resume, run_dir, logger, logger.mode, hydra.launcher.n_jobs]

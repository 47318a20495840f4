# A Hydra launcher preset for hydra-ray-launcher: every job of the sweep becomes a Ray task on
# an existing Ray cluster. Not under conf/ because it needs the plugin (see launchers/README.md):
#   pip install -e '.[ray]' && pip install --no-deps hydra-ray-launcher==1.2.2
#   python -m footsteps.train -m 'hydra.searchpath=[file://launchers/ray]' \
#     hydra/launcher=ray_cluster arch=simple,locomotion,general seed=0,1,2
defaults:
  - ray

ray:
  init:
    address: auto          # the cluster `ray start --head` made; null: a local Ray instance
  remote:
    num_cpus: 8            # per job = its torch_threads and env.num_threads (thread budget)
    max_retries: 3         # a job whose node died is run again: it resumes from its checkpoint

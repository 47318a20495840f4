# SLURM through hydra-submitit-launcher, with this project's defaults: one job per sweep point,
# requeued on timeout or preemption into the same job folder, where training resumes from the
# job's last checkpoint (see launchers/README.md and docs/sweeps.md).
#   python -m footsteps.train -m hydra/launcher=slurm hydra.launcher.partition=gpu \
#     hydra.sweep.dir=$SCRATCH/footsteps/arch-sweep arch=simple,locomotion,general seed=0,1,2
defaults:
  - submitit_slurm

partition: null          # the cluster's default partition; set it (or qos/account) per cluster
timeout_min: 1440        # per requeue: a 100e6-frame run takes several requeues on short queues
cpus_per_task: 16        # = torch_threads and env.num_threads of the job (per-job thread budget)
mem_gb: 32
gpus_per_node: null      # the PPO update is CPU-sized; set 1 with device=cuda
tasks_per_node: 1
nodes: 1
# submitit asks SLURM for USR2 this long before the time limit (and on a signalled preemption):
# the job saves a checkpoint at the next minibatch boundary and submitit requeues it.
signal_delay_s: 180
max_num_timeout: 30      # requeues after time limits (preemptions do not count)
additional_parameters:
  requeue: true          # sbatch --requeue: SLURM may requeue the job itself when preempting it
array_parallelism: 64    # jobs of the sweep running at once
setup: null              # e.g. ["source ~/footsteps/.venv/bin/activate"]

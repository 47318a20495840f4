#!/bin/bash
# One training run on SLURM without Hydra's submitit launcher (a template: edit the #SBATCH lines).
# Sweeps go through `hydra/launcher=slurm` instead (launchers/README.md); this is for a single
# long run, e.g.:
#   RUN_DIR=$SCRATCH/footsteps/locomotion-s0 sbatch launchers/slurm/train.sbatch arch=locomotion seed=0
#
# Preemption and time limits: SLURM sends SIGUSR2 180 s before the limit (--signal below), and on
# preemption SIGTERM (or SIGUSR2 where SlurmctldParameters=preempt_send_user_signal). The trainer
# saves a checkpoint at the next minibatch boundary and exits 0 with status.json state=stopped;
# this script then requeues the job, which resumes from the checkpoint in the same RUN_DIR.
#SBATCH --job-name=footsteps
#SBATCH --partition=CHANGE_ME
#SBATCH --time=24:00:00
#SBATCH --cpus-per-task=16
#SBATCH --mem=32G
#SBATCH --signal=USR2@180
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=%x-%j.out
set -uo pipefail

: "${RUN_DIR:?set RUN_DIR to the run folder (the same on every requeue)}"
cd "${FOOTSTEPS_ROOT:-$SLURM_SUBMIT_DIR}"
source .venv/bin/activate

# srun: the signal goes to the python process; exec-less so this script can requeue afterwards.
srun --kill-on-bad-exit=1 python -m footsteps.train run_dir="$RUN_DIR" \
  torch_threads="$SLURM_CPUS_PER_TASK" env.num_threads="$SLURM_CPUS_PER_TASK" \
  hydra.run.dir="$RUN_DIR/hydra" "$@"
code=$?

state=$(python -c "import json,sys; print(json.load(open(sys.argv[1]))['state'])" "$RUN_DIR/status.json" 2>/dev/null)
if [ "$state" = "stopped" ]; then
  echo "stopped by a signal at $(date): requeueing $SLURM_JOB_ID"
  scontrol requeue "$SLURM_JOB_ID"
fi
exit $code

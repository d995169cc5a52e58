#!/bin/bash
# Data-parallel training under Slurm (docs/training.md, "Training on GPUs and clusters"): srun
# starts one hograspflow rank per task; each reads SLURM_PROCID / SLURM_STEP_NUM_TASKS /
# SLURM_LOCALID,
# and all of them meet at the first node's store (MASTER_ADDR:MASTER_PORT, set below).
#
#   DATA=/shared/hograspnet_labels RUN=/shared/runs/r1 sbatch scripts/slurm/train.sbatch
#
# The run folder must be on a file system every node sees: rank 0 writes the checkpoints and
# every rank resumes from them (sbatch the same script again to continue a run).
#SBATCH --job-name=hograspflow-train
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=2
#SBATCH --cpus-per-task=8
#SBATCH --time=24:00:00
# SIGTERM to every rank 5 minutes before the time limit: they stop after the same step, rank 0
# checkpoints it, and sbatch-ing the script again resumes there.
#SBATCH --signal=TERM@300
set -euo pipefail
: "${DATA:?set DATA to the dataset folder}"
: "${RUN:?set RUN to the run folder}"
CONFIG=${CONFIG:-configs/small.json}
MASTER_ADDR=$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)
# A port per job (20000-39999), so two jobs sharing a first node do not meet at one store.
MASTER_PORT=${MASTER_PORT:-$((20000 + SLURM_JOB_ID % 20000))}
export MASTER_ADDR MASTER_PORT
export HGF_THREADS=${SLURM_CPUS_PER_TASK:-1}
# --kill-on-bad-exit: a failed rank ends the job; the others would otherwise stop only after
# --dist-timeout seconds with an error naming the collective they waited for.
srun --kill-on-bad-exit=1 build/src/hograspflow train --config "$CONFIG" --data "$DATA" \
  --out "$RUN" --dist-timeout 600

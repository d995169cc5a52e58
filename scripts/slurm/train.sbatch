#!/bin/bash
# Data-parallel training under Slurm (docs/training.md, "Training on GPUs and clusters"): srun
# starts one hograspflow rank per task; each reads SLURM_PROCID / SLURM_NTASKS / SLURM_LOCALID,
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
set -euo pipefail
: "${DATA:?set DATA to the dataset folder}"
: "${RUN:?set RUN to the run folder}"
CONFIG=${CONFIG:-configs/small.json}
MASTER_ADDR=$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)
MASTER_PORT=${MASTER_PORT:-29500}
export MASTER_ADDR MASTER_PORT
export HGF_THREADS=${SLURM_CPUS_PER_TASK:-1}
# --kill-on-bad-exit: a failed rank ends the job; the others would otherwise stop only after
# --dist-timeout seconds with an error naming the collective they waited for.
srun --kill-on-bad-exit=1 build/src/hograspflow train --config "$CONFIG" --data "$DATA" \
  --out "$RUN" --dist-timeout 600

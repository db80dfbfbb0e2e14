#!/bin/bash
# A Slurm job array running one shard of a Driveway experiment per array task.
#
#   sbatch --array=1-16 deploy/slurm.sh experiment.toml results
#   driveway experiment merge results --csv results.csv     # once every task has ended
#
# Every task must see the experiment file, its layouts and meshes, and the results folder
# (a shared file system). Task K of N writes results/shard-K-of-N.json; the shards merge
# into exactly the unsharded result, whatever the order they ran in.
#SBATCH --job-name=driveway-experiment
#SBATCH --cpus-per-task=4
#SBATCH --time=04:00:00
#SBATCH --output=driveway-%A_%a.log
set -euo pipefail
exp=${1:?usage: sbatch --array=1-N slurm.sh EXPERIMENT.toml [OUT_DIR]}
out=${2:-results}
n=${SLURM_ARRAY_TASK_COUNT:?run this as a job array: sbatch --array=1-N}
k=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-1} + 1))
exec "${DRIVEWAY:-driveway}" experiment "$exp" --shard "$k/$n" --out "$out" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}"

#!/usr/bin/env bash
# One shard of a strata study per task of a Slurm job array, on a GPU node. Submit with
# submit-slurm.sh (which also queues the merge), or by hand:
#   sbatch --array=1-16 studies/cluster/slurm.sh studies/paper.toml /shared/results/paper
#   strata study merge /shared/results/paper/shard-*-of-16 -o /shared/results/paper/merged
# A task that is requeued or resubmitted resumes its shard folder: nothing is lost or
# run twice. $STRATA names the binary (default: strata on PATH).
#SBATCH --job-name=strata-study
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=8
#SBATCH --mem=32G
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --output=strata-study-%A_%a.log
set -euo pipefail
study=${1:?usage: sbatch --array=1-N slurm.sh STUDY.toml RESULTS_DIR}
results=${2:?usage: sbatch --array=1-N slurm.sh STUDY.toml RESULTS_DIR}
k=${SLURM_ARRAY_TASK_ID:?run as a job array task (sbatch --array=1-N)}
n=${SLURM_ARRAY_TASK_COUNT:?run as a job array task (sbatch --array=1-N)}
dir="$results/shard-$k-of-$n"
resume=()
if [[ -e "$dir/study.json" ]]; then
    resume=(--resume)
fi
mkdir -p "$results"
exec "${STRATA:-strata}" study "$study" -o "$dir" --shard "$k/$n" "${resume[@]}"

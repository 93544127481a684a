#!/usr/bin/env bash
# Queues a study as N shard tasks (slurm.sh) and a merge that runs once all succeeded:
#   studies/cluster/submit-slurm.sh studies/paper.toml /shared/results/paper 16
set -euo pipefail
study=${1:?usage: submit-slurm.sh STUDY.toml RESULTS_DIR SHARDS}
results=${2:?usage: submit-slurm.sh STUDY.toml RESULTS_DIR SHARDS}
n=${3:?usage: submit-slurm.sh STUDY.toml RESULTS_DIR SHARDS}
here=$(dirname "$0")
job=$(sbatch --parsable --array="1-$n" "$here/slurm.sh" "$study" "$results")
sbatch --dependency="afterok:$job" --job-name=strata-merge --time=2:00:00 \
    --output=strata-merge-%j.log \
    --wrap "rm -rf $results/merged && ${STRATA:-strata} study merge $results/shard-*-of-$n -o $results/merged"
echo "queued shards as job $job; the merge writes $results/merged/report.html"

#!/usr/bin/env bash
# A Slurm array job: each task replays its shard of the recordings listed in
# recordings.txt (one path per line, on a filesystem every node sees), then a
# dependent job merges the shards into the unsharded table.
#
#   sbatch --array=1-16 deploy/slurm/replay_array.sh recordings.txt runs/
#   sbatch --dependency=afterok:<array job id> --wrap "pedrisk merge runs/shard-* --out runs/merged"
#
# `--shard auto` reads SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT (ids may
# start at 0 or 1: SLURM_ARRAY_TASK_MIN is taken into account).
#SBATCH --job-name=pedrisk-replay
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=04:00:00
set -euo pipefail
list="$1"; out="$2"
mapfile -t recordings < "$list"
pedrisk replay "${recordings[@]}" --shard auto --threads "${SLURM_CPUS_PER_TASK:-2}" \
    --out "$out/shard-${SLURM_ARRAY_TASK_ID}"

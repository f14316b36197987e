#!/usr/bin/env bash
# Expert collection of a recipe in N shards: one Slurm array task per shard, all writing one
# dataset folder on a file system every node sees (docs/scaling.md, "Slurm array").
#   sbatch --array=1-8 docs/scaling/slurm-collect.sbatch                    # gen2b in 8 shards
#   SCENARIO=gen1c OUT=/shared/data sbatch --array=1-4 docs/scaling/slurm-collect.sbatch --noise low
# Task K of an array of N runs `parking-collect ... --shard K/N`: the array must count from 1
# (K is 1..N). The shards share the dataset's lock (each holds its own shard exclusively,
# so a shard started twice is refused) and each merges its routes into manifest.json; a
# killed task resumes where it stopped when it runs again (sbatch --requeue, or resubmit the
# one index). Arguments after the script go to parking-collect.
#SBATCH --job-name=parking-collect
#SBATCH --array=1-8
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=04:00:00
#SBATCH --output=parking-collect-%A_%a.out
set -euo pipefail
K=${SLURM_ARRAY_TASK_ID:?run under sbatch --array=1-N (or set SLURM_ARRAY_TASK_ID)}
N=${SHARDS:-${SLURM_ARRAY_TASK_COUNT:?set SHARDS to the number of shards}}
SCENARIO=${SCENARIO:-gen2b}
OUT=${OUT:-$PWD/data}
export OMP_NUM_THREADS=1 EGL_PLATFORM=${EGL_PLATFORM:-surfaceless}
export SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy
echo "parking-collect shard $K/$N of $SCENARIO into $OUT on $(hostname)"
exec parking-collect --scenario "$SCENARIO" --driver expert --headless --no-tui \
  --shard "$K/$N" --render-workers "${RENDER_WORKERS:-1}" --out "$OUT" "$@"

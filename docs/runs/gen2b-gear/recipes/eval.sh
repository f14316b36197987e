#!/bin/bash
# eval.sh ROW [test|held]: the closed-loop test of /work/runs/abl/ROW/last.pt, 96 tasks, one worker
# (two of these run side by side on the two cores); resumable (--resume when a log exists)
set -u
row=$1; which=${2:-test}
export EGL_PLATFORM=surfaceless
out=/work/runs/abl/$row/eval-$which
seed=0; [ "$which" = held ] && seed=9000
res=""; [ -f $out/tasks.jsonl ] && res="--resume"
[ -f $out/summary.json ] && { echo "$out done"; exit 0; }
exec parking-eval --checkpoint /work/runs/abl/$row/last.pt --epochs 1 --workers 1 --initial-seed $seed --out $out $res

#!/bin/bash
# dagger.sh ROW SHARD: the policy ROW drives its test failures moved onto the training slots
# (ROW/eval-test/failures.toml, fresh seeds), the expert labels every frame; model-view sensors
set -u
row=$1; shard=$2
export EGL_PLATFORM=surfaceless
exec parking-collect --schedule /work/runs/abl/$row/eval-test/failures.toml --driver model \
  --checkpoint /work/runs/abl/$row/last.pt --headless --no-tui --out /work/data/dagger-$row \
  --sensors cpu --max-attempts 1 --time-limit 30 --render-workers 0 --shard $shard

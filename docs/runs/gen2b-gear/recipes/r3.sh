#!/bin/bash
# row 3: row 2 + one DAgger round: fine-tuned 2 epochs on gen2b + the DAgger routes, labels
set -u
export EGL_PLATFORM=surfaceless
while pgrep -f "dagger.sh r2-gear-hold" >/dev/null || pgrep -f "out /work/data/dagger-r2-gear-hold" >/dev/null; do sleep 10; done
rm -rf /work/sets/r3/dagger && cp -al /work/data/dagger-r2-gear-hold /work/sets/r3/dagger
mkdir -p /work/runs/abl/r3-dagger
[ -f /work/runs/abl/r3-dagger/last.pt ] || cp /work/runs/abl/r2-gear-hold/last.pt /work/runs/abl/r3-dagger/last.pt
exec parking-train --data /work/sets/r3 --config /work/runs/configs/gear-hold.toml --threads 1 \
  --out /work/runs/abl/r3-dagger --resume --epochs 7 --targets label

#!/bin/bash
# row 4: row 3 + noise-injected expert routes (DART, 128 routes on the training slots):
# fine-tuned 1 epoch on gen2b + the DAgger routes + DART, the expert's labels
set -u
export EGL_PLATFORM=surfaceless
while ! grep -q "parking-train: done" /work/runs/abl/r3-dagger.log; do sleep 10; done
while pgrep -f "gen2b-dart.toml" >/dev/null; do sleep 10; done
mkdir -p /work/sets/r4
[ -d /work/sets/r4/gen2b ] || cp -al /work/data/gen2b /work/sets/r4/gen2b
[ -d /work/sets/r4/dagger ] || cp -al /work/data/dagger-r2-gear-hold /work/sets/r4/dagger
rm -rf /work/sets/r4/dart && cp -al /work/data/gen2b-dart /work/sets/r4/dart
mkdir -p /work/runs/abl/r4-dart
[ -f /work/runs/abl/r4-dart/last.pt ] || cp /work/runs/abl/r3-dagger/last.pt /work/runs/abl/r4-dart/last.pt
exec parking-train --data /work/sets/r4 --config /work/runs/configs/gear-hold.toml --threads 1 \
  --out /work/runs/abl/r4-dart --resume --epochs 8 --targets label

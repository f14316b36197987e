#!/usr/bin/env bash
# Multi-node training: torchrun on every node of the allocation, one rendezvous (c10d) on
# the first node, DDP across all GPUs (docs/training.md, "One GPU, many GPUs, many nodes";
# docs/scaling.md, "Multi-node torchrun").
#   DATA=/shared/data/gen2b OUT=/shared/runs/p8 sbatch --nodes=2 docs/scaling/slurm-train.sbatch
# The data, --out and the training cache must be on a file system every node sees: rank 0
# builds the cache and writes the checkpoints, the other ranks read the cache after it.
# --batch-size is per GPU (the global batch is batch x nodes x GPUs per node). Arguments
# after the script go to parking-train (e.g. --epochs 30 --batch-size 4).
# Without Slurm (or to test it on one machine) run one node's part yourself, once per node:
#   NNODES=2 NODE_RANK=0 HEAD_NODE=host0 GPUS_PER_NODE=4 docs/scaling/slurm-train.sbatch --node
#SBATCH --job-name=parking-train
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --gpus-per-node=4
#SBATCH --cpus-per-task=16
#SBATCH --time=24:00:00
#SBATCH --output=parking-train-%j.out
set -euo pipefail
if [ "${1:-}" != --node ]; then  # the batch step (first node): one launcher per node
  exec srun --ntasks-per-node=1 --kill-on-bad-exit=1 "$0" --node "$@"
fi
shift
NNODES=${NNODES:-${SLURM_NNODES:-1}}
NODE_RANK=${NODE_RANK:-${SLURM_NODEID:-0}}
HEAD_NODE=${HEAD_NODE:-$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)}
GPUS_PER_NODE=${GPUS_PER_NODE:-$(nvidia-smi -L | wc -l)}
DEVICE=${DEVICE:-cuda}
DATA=${DATA:?set DATA to the dataset folder}
OUT=${OUT:?set OUT to the run folder}
CONFIG=${CONFIG:-paper}
echo "node $NODE_RANK/$NNODES on $(hostname): $GPUS_PER_NODE processes, rendezvous $HEAD_NODE"
exec torchrun --nnodes "$NNODES" --node_rank "$NODE_RANK" --nproc_per_node "$GPUS_PER_NODE" \
  --rdzv_id "${SLURM_JOB_ID:-parking-train}" --rdzv_backend c10d \
  --rdzv_endpoint "$HEAD_NODE:${RDZV_PORT:-29500}" \
  -m trainer.training.train --data "$DATA" --config "$CONFIG" --out "$OUT" \
  --device "$DEVICE" --cache-dir "${CACHE_DIR:-$OUT/cache}" "$@"

#!/usr/bin/env bash
# The guided one-shot network's recipe (docs/training.md, run 18), on this machine's
# 2 cores: the shipped one-shot network (python/dpcn/checkpoints/intention_small.pt)
# fine-tuned on guided heuristic channels (--guidance guide: along each agent's
# congestion-aware guide path) by imitation of LaCAM (a node budget per plan, so labels
# follow the seed), half the iterations driven by the student (DAgger), on the core's
# generated maps only (training-small: POGEMA-scale mazes and random maps;
# training-structured: rooms, mazes, warehouse shelving, open maps with walls;
# training-mixed: those and the paper's random worlds), teams of 32 and 64, 95 minutes on
# one core; then the held-out selection (training/select_oneshot.py: 32 and 64 agents on
# training-small and training-structured maps of a seed far from training's) picks the
# checkpoint with the highest solved share, which is exported.
# Usage:
#   bash scripts/train_oneshot.sh [OUT_DIR]      (default runs/oneshot)
# SCALE=0.02 shrinks the time budget (a smoke test in a few minutes). THREADS=N gives the
# core N threads and torch N (a bigger machine; results then differ from the shipped run's).
# DEVICE=cuda runs the network's updates on a GPU (the same recipe where a device is
# lent; collection stays on the CPU's THREADS), e.g. DEVICE=cuda THREADS=16.
# The result: OUT_DIR/intention_oneshot.pt and .safetensors; to use it:
#   dpcn eval --suite pogema-mazes --policy checkpoint:OUT_DIR/intention_oneshot.pt
set -euo pipefail
OUT=${1:-runs/oneshot}
SCALE=${SCALE:-1}
THREADS=${THREADS:-1}
DPCN=${DPCN:-dpcn}
DEVICE=${DEVICE:-cpu}
PY=${PYTHON:-python}
mins() { python3 -c "print(max(0.05, $1 * $SCALE))"; }
ROOT=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$OUT"

$DPCN train intention --device "$DEVICE" --config "$ROOT/training/run8c/args.json" \
    --init "$ROOT/python/dpcn/checkpoints/intention_small.pt" \
    --guidance guide --teacher lacam --teacher-nodes 2000 --learning-rate 3e-4 \
    --imitation-share 1.0 --imitation-drive mixed --dagger-share 0.5 \
    --map-mix training-small,training-structured,training-mixed --agent-ladder 32,64 \
    --envs 12 --seed 81 --time-limit-min "$(mins 95)" --threads "$THREADS" \
    --torch-threads "$THREADS" --checkpoint-every 20 --out "$OUT/run"
# held-out selection among the last checkpoints and the final one
mapfile -t CKPTS < <(ls -t "$OUT"/run/ckpt_*.pt 2>/dev/null | head -3)
$PY "$ROOT/training/select_oneshot.py" "${CKPTS[@]}" "$OUT/run/final.pt" --agents 32,64 \
    --instances 32 --json "$OUT/select.json"
BEST=$($PY - "$OUT/select.json" <<'PYEOF'
import json, sys
rows = json.load(open(sys.argv[1]))
best = max(rows, key=lambda r: sum(s["sr"] for s in r["settings"]))
print(best["checkpoint"])
PYEOF
)
cp "$BEST" "$OUT/intention_oneshot.pt"
$DPCN export-weights "$OUT/intention_oneshot.pt" "$OUT/intention_oneshot.safetensors"
echo "done: $OUT/intention_oneshot.pt (from $BEST)"

#!/usr/bin/env bash
# The shipped lifelong network's recipe (docs/training.md, run 17), on this machine's
# 2 cores: the shipped one-shot network (python/dpcn/checkpoints/intention_small.pt)
# fine-tuned on guided heuristic channels (--guidance guide) by imitation of guided PIBT
# (the lifelong expert: PIBT along congestion-aware guide paths), half the iterations
# driven by the student (DAgger), on the core's generated maps only (training-structured:
# rooms, mazes, warehouse shelving, open maps with walls; training-mixed: those and the
# paper's random worlds), teams of 32, 64 and 128, 80 minutes on one core; then the
# checkpoint with the highest held-out throughput (training/select_lifelong.py: 64 and
# 128 agents on training-structured maps of a seed far from training's) is exported.
# Usage:
#   bash scripts/train_lifelong.sh [OUT_DIR]      (default runs/lifelong)
# SCALE=0.02 shrinks the time budget (a smoke test in a few minutes). THREADS=N gives the
# core N threads and torch N (a bigger machine; results then differ from the shipped run's).
# DEVICE=cuda runs the network's updates on a GPU (the same recipe where a device is
# lent; collection stays on the CPU's THREADS), e.g. DEVICE=cuda THREADS=16.
# The result: OUT_DIR/intention_lifelong.pt and .safetensors; to use it:
#   dpcn eval --suite pogema-lifelong-warehouse --policy checkpoint:OUT_DIR/intention_lifelong.pt
set -euo pipefail
OUT=${1:-runs/lifelong}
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
    --lifelong --guidance guide --learning-rate 3e-4 --imitation-share 1.0 \
    --imitation-drive mixed --dagger-share 0.5 --teacher pibt \
    --map-mix training-structured,training-mixed --agent-ladder 32,64,128 --envs 12 \
    --episode-steps 256 --seed 71 --time-limit-min "$(mins 80)" --threads "$THREADS" \
    --torch-threads "$THREADS" --checkpoint-every 20 --out "$OUT/run"
# held-out selection among the last checkpoints and the final one
mapfile -t CKPTS < <(ls -t "$OUT"/run/ckpt_*.pt 2>/dev/null | head -4)
$PY "$ROOT/training/select_lifelong.py" "${CKPTS[@]}" "$OUT/run/final.pt" --agents 64,128 \
    --instances 32 --json "$OUT/select.json"
BEST=$($PY - "$OUT/select.json" <<'PYEOF'
import json, sys
rows = json.load(open(sys.argv[1]))
best = max(rows, key=lambda r: sum(s["throughput"] for s in r["settings"]))
print(best["checkpoint"])
PYEOF
)
cp "$BEST" "$OUT/intention_lifelong.pt"
$DPCN export-weights "$OUT/intention_lifelong.pt" "$OUT/intention_lifelong.safetensors"
echo "done: $OUT/intention_lifelong.pt (from $BEST)"

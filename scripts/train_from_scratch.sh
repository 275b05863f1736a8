#!/usr/bin/env bash
# The shipped planner's recipe from nothing, on this machine's 2 cores (docs/training.md):
#   1. behaviour cloning of the core's PIBT expert          30 min
#   2. DAgger with PIBT labels                               12 min
#   3. run 5: LaCAM imitation, teacher-driven 70% / DAgger 30%, paper worlds at the
#      evaluation densities plus mixed training maps, teams 32-128       110 min
#   4. run 8a: run 5 resumed with the same flags                          33 min
#   5. run 8c: from 8a at lr 1e-4, the student driving half the iterations  70 min
#   6. PNSE: 50 updates of supervised warm start from LaCAM's winners  ~8 min
# About 4 h 25 min in all (over the 3-hour target: docs/training.md). Usage:
#   bash scripts/train_from_scratch.sh [OUT_DIR]      (default runs/scratch)
# SCALE=0.02 shrinks every time budget (a smoke test of the chain in a few minutes).
# DEVICE=cuda runs the intention network's updates on a GPU (PNSE trains on the CPU).
# The result: OUT_DIR/intention.pt and OUT_DIR/pnse.pt, with their .safetensors; to use
# them: dpcn eval --policy checkpoint:OUT_DIR/intention.pt --pnse OUT_DIR/pnse.pt
set -euo pipefail
OUT=${1:-runs/scratch}
SCALE=${SCALE:-1}
DPCN=${DPCN:-dpcn}
DEVICE=${DEVICE:-cpu}
mins() { python3 -c "print(max(0.05, $1 * $SCALE))"; }
mkdir -p "$OUT"

$DPCN train intention --device "$DEVICE" --imitation-share 1.0 --time-limit-min "$(mins 30)" \
    --total-agent-steps 100000000 --out "$OUT/bc" --seed 1 --checkpoint-every 25
$DPCN train intention --device "$DEVICE" --init "$OUT/bc/final.pt" --imitation-share 1.0 \
    --imitation-drive policy --learning-rate 5e-4 --time-limit-min "$(mins 12)" \
    --total-agent-steps 100000000 --out "$OUT/dagger" --seed 2 --checkpoint-every 20
$DPCN train intention --device "$DEVICE" --init "$OUT/dagger/final.pt" \
    --imitation-share 1.0 --imitation-drive mixed --dagger-share 0.3 --teacher lacam \
    --teacher-nodes 2000 --map-mix random:40x40:0.3,random:40x40:0.15,training-mixed \
    --agent-ladder 32,64,128 --envs 18 --learning-rate 3e-4 --time-limit-min "$(mins 110)" \
    --total-agent-steps 10000000000 --out "$OUT/lacam" --seed 11 --checkpoint-every 20
LACAM_FLAGS=(--imitation-share 1.0 --imitation-drive mixed --teacher lacam --teacher-nodes 2000
    --map-mix random:40x40:0.3,random:40x40:0.15,training-mixed --agent-ladder 32,64,128 --envs 18
    --total-agent-steps 10000000000 --checkpoint-every 20)
# 8a: the same run resumed; its clock carries on, so the limit is run 5's plus 33 minutes
$DPCN train intention --device "$DEVICE" --resume "$OUT/lacam/final.pt" "${LACAM_FLAGS[@]}" --dagger-share 0.3 \
    --learning-rate 3e-4 --time-limit-min "$(mins 143)" --out "$OUT/lacam-8a" --seed 11
$DPCN train intention --device "$DEVICE" --init "$OUT/lacam-8a/final.pt" "${LACAM_FLAGS[@]}" --dagger-share 0.5 \
    --learning-rate 1e-4 --time-limit-min "$(mins 70)" --out "$OUT/lacam-8c" --seed 12
cp "$OUT/lacam-8c/final.pt" "$OUT/intention.pt"
$DPCN train pnse --intention "$OUT/intention.pt" --map random:40x40:0.3 --agents 64 --envs 8 \
    --warm-start-updates 50 --total-updates 50 --teacher lacam --teacher-nodes 2000 \
    --time-limit-min "$(mins 10)" --seed 13 --out "$OUT/pnse" --checkpoint-every 25
cp "$OUT/pnse/final.pt" "$OUT/pnse.pt"
$DPCN export-weights "$OUT/intention.pt" "$OUT/intention.safetensors"
$DPCN export-weights "$OUT/pnse.pt" "$OUT/pnse.safetensors"
echo "done: $OUT/intention.pt $OUT/pnse.pt"

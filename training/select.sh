#!/usr/bin/env bash
# Checkpoint selection as docs/training.md does it: a held-out seed (1 unless SEED=...),
# the ablation's 40x40 30% settings at 64 and 128 agents, 100 instances each, native engine.
#   bash training/select.sh CKPT.pt ...          (winner random: the intention net alone)
#   WINNER=pnse bash training/select.sh CKPT.pt  (with the shipped PNSE)
#   PNSE=runs/run9/final.pt SEED=2 bash training/select.sh python/dpcn/checkpoints/intention_small.pt
#                                                (with that PNSE: PNSE selection)
# The eval JSON goes beside the checkpoint, or into JSON_DIR.
set -euo pipefail
seed=${SEED:-1}
winner=${WINNER:-random}
pnse_args=()
tag=
if [ -n "${PNSE:-}" ]; then
  psf=${PNSE%.pt}.safetensors
  [ -f "$psf" ] || dpcn export-weights "$PNSE" "$psf" >/dev/null
  pnse_args=(--pnse "$psf")
  winner=pnse
  tag=_$(basename "${PNSE%.pt}")
fi
for ck in "$@"; do
  sf=${ck%.pt}.safetensors
  [ -f "$sf" ] || dpcn export-weights "$ck" "$sf" >/dev/null
  out=${JSON_DIR:-$(dirname "$ck")}/$(basename "${ck%.pt}")$tag.seed$seed.json
  dpcn eval --suite ablation --settings 64a_40x40_d30,128a_40x40_d30 --instances "${N:-100}" \
     --seed "$seed" --policy "checkpoint:$ck" --winner "$winner" "${pnse_args[@]}" \
     --engine native --json "$out" >/dev/null
  python3 - "$ck${PNSE:+ + $PNSE}" "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[2]))
print(sys.argv[1], [(s["setting"], s["sr"], round(s["el_over_lb"], 3)) for s in d["settings"]])
PY
done

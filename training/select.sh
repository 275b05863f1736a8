#!/usr/bin/env bash
# Checkpoint selection as docs/training.md does it: held-out seed 1, the ablation's
# 40x40 30% settings at 64 and 128 agents, 100 instances each, native engine.
#   bash training/select.sh CKPT.pt ...          (winner random: the intention net alone)
#   WINNER=pnse bash training/select.sh CKPT.pt  (with the shipped PNSE)
set -euo pipefail
for ck in "$@"; do
  sf=${ck%.pt}.safetensors
  [ -f "$sf" ] || dpcn export-weights "$ck" "$sf" >/dev/null
  out=${ck%.pt}.seed1.json
  dpcn eval --suite ablation --settings 64a_40x40_d30,128a_40x40_d30 --instances "${N:-100}" \
     --seed 1 --policy "checkpoint:$ck" --winner "${WINNER:-random}" --engine native \
     --json "$out" >/dev/null
  python3 - "$ck" "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[2]))
print(sys.argv[1], [(s["setting"], s["sr"], round(s["el_over_lb"], 3)) for s in d["settings"]])
PY
done

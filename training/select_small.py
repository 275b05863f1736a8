"""Checkpoint selection on held-out small maps (the `training-small` generator: wall
mazes and random maps of POGEMA's scale, 17-21 a side), never POGEMA's evaluation maps.

    python training/select_small.py CKPT.pt [CKPT.pt ...] [--agents 32,48,64] \
        [--instances 64] [--seed 1] [--winner pnse] [--shield none] [--json OUT]

Instance k of a setting is `Source.parse("training-small", A).instance(seed, k)`, with a
seed far from the training runs' (they use small seeds: env e of a run draws from the
run's seed and e). Prints SR and mean SOC/LB per agent count and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dpcn import _core
from dpcn.eval.planner import RunOptions, make_planner
from dpcn.eval.runner import make_env, play
from dpcn.nets.export import export_weights

#: Held-out stream: far from every training run's seed.
HELD_OUT_SEED = 1_000_000


def evaluate(opt: RunOptions, agents: int, n: int, seed: int, max_steps: int) -> dict:
    source = _core.Source.parse("training-small", agents)
    instances = [source.instance(HELD_OUT_SEED + seed, k) for k in range(n)]
    env = make_env(instances, agents, max_steps, opt, min(n, opt.envs))
    policy, winner = make_planner(opt, env)
    played = play(env, n, policy, winner, opt, seed, max_steps)
    solved = [bool(played.rows[g]["solved"]) for g in range(n)]
    lb = np.array([np.asarray(inst.distances()).sum() for inst in instances], float)
    ok = played.soc >= 0
    return {
        "agents": agents,
        "instances": n,
        "sr": float(np.mean(solved)),
        "soc_over_lb": float(np.mean(played.soc[ok] / np.maximum(lb[ok], 1))) if ok.any() else None,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--agents", default="32,48,64")
    ap.add_argument("--instances", type=int, default=64)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--winner", default="pnse")
    ap.add_argument("--shield", default="none")
    ap.add_argument("--max-steps", type=int, default=128, help="POGEMA's horizon on these maps")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    out = []
    for ck in a.checkpoints:
        policy = "learned" if ck == "shipped" else f"checkpoint:{ck}"
        if ck != "shipped" and not Path(ck).with_suffix(".safetensors").exists():
            # the native engine reads the weights beside the checkpoint
            export_weights(ck, Path(ck).with_suffix(".safetensors"))
        opt = RunOptions(
            suite="held-out", policy=policy, winner=a.winner, shield=a.shield, engine="native"
        )
        rows = [
            evaluate(opt, int(k), a.instances, a.seed, a.max_steps) for k in a.agents.split(",")
        ]
        out.append({"checkpoint": ck, "winner": a.winner, "shield": a.shield, "settings": rows})
        cells = "  ".join(
            f"{r['agents']}a SR {r['sr']:.3f} SOC/LB {r['soc_over_lb'] or float('nan'):.3f}"
            for r in rows
        )
        print(f"{ck}: {cells}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

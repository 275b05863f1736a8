"""Checkpoint selection for lifelong MAPF on held-out generated maps (the
`training-structured` generator: rooms, mazes, warehouse shelving, open maps with walls),
never POGEMA's evaluation maps.

    python training/select_lifelong.py CKPT.pt [CKPT.pt | shipped ...] [--agents 32,64,128] \
        [--instances 32] [--horizon 256] [--shield none] [--argmax] [--json OUT]

Instance k of a setting is `Source.parse("training-structured", A).instance(seed, k)` with
a seed far from the training runs'; each runs lifelong MAPF for `--horizon` timesteps
(goals drawn from the seed). Prints the throughput (goals reached per timestep, mean over
the instances) per agent count and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dpcn import _core
from dpcn.eval.planner import RunOptions
from dpcn.eval.runner import make_env, make_planner, play
from dpcn.nets.export import export_weights

#: Held-out stream: far from every training run's seed.
HELD_OUT_SEED = 2_000_000


def evaluate(opt: RunOptions, agents: int, n: int, seed: int, horizon: int) -> dict:
    source = _core.Source.parse("training-structured", agents)
    instances = [source.instance(HELD_OUT_SEED + seed, k) for k in range(n)]
    env = make_env(instances, agents, horizon, opt, min(n, opt.envs), lifelong=True)
    policy, winner = make_planner(opt, env)
    played = play(env, n, policy, winner, opt, seed, horizon)
    tp = [played.rows[g]["goals_reached"] / horizon for g in range(n)]
    return {"agents": agents, "instances": n, "throughput": float(np.mean(tp))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="checkpoint files, or `shipped`")
    ap.add_argument("--agents", default="32,64,128")
    ap.add_argument("--instances", type=int, default=32)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--horizon", type=int, default=256)
    ap.add_argument("--shield", default="none")
    ap.add_argument("--argmax", action="store_true", help="argmax intentions (no sampling)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    out = []
    for ck in a.checkpoints:
        policy = "learned" if ck == "shipped" else f"checkpoint:{ck}"
        if ck != "shipped" and not Path(ck).with_suffix(".safetensors").exists():
            # the native engine reads the weights beside the checkpoint
            export_weights(ck, Path(ck).with_suffix(".safetensors"))
        opt = RunOptions(
            suite="held-out",
            policy=policy,
            shield=a.shield,
            engine="native",
            lifelong=True,
            sample=not a.argmax,
        )
        rows = [evaluate(opt, int(k), a.instances, a.seed, a.horizon) for k in a.agents.split(",")]
        out.append({"checkpoint": ck, "shield": a.shield, "argmax": a.argmax, "settings": rows})
        cells = "  ".join(f"{r['agents']}a TP {r['throughput']:.3f}" for r in rows)
        print(f"{ck}: {cells}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

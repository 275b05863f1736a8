"""Checkpoint selection for one-shot MAPF on held-out generated maps (`training-small`:
POGEMA-scale mazes and random maps; `training-structured`: rooms, mazes, warehouse
shelving, open maps with walls), never POGEMA's evaluation maps.

    python training/select_oneshot.py CKPT.pt [CKPT.pt | shipped ...] [--agents 32,64] \
        [--maps training-small,training-structured] [--instances 32] [--max-steps 128] \
        [--shield none] [--json OUT]

Instance k of a setting is `Source.parse(MAP, A).instance(seed, k)` with a seed far
from the training runs'. Prints the share solved within the step limit (SR) and the mean
sum of costs (POGEMA's count: every instance, T for an agent off its goal) per map and
agent count, and writes JSON.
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
HELD_OUT_SEED = 3_000_000


def evaluate(opt: RunOptions, source: str, agents: int, n: int, seed: int, t: int) -> dict:
    src = _core.Source.parse(source, agents)
    instances = [src.instance(HELD_OUT_SEED + seed, k) for k in range(n)]
    env = make_env(instances, agents, t, opt, min(n, opt.envs))
    policy, winner = make_planner(opt, env)
    played = play(env, n, policy, winner, opt, seed, t)
    sr = np.mean([bool(played.rows[g]["solved"]) for g in range(n)])
    soc = np.mean([played.costs[g][0] for g in range(n)])
    return {"map": source, "agents": agents, "instances": n, "sr": float(sr), "soc": float(soc)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="checkpoint files, or `shipped`")
    ap.add_argument("--agents", default="32,64")
    ap.add_argument("--maps", default="training-small,training-structured")
    ap.add_argument("--instances", type=int, default=32)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-steps", type=int, default=128)
    ap.add_argument("--shield", default="none")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    out = []
    for ck in a.checkpoints:
        policy = "learned" if ck == "shipped" else f"checkpoint:{ck}"
        if ck != "shipped" and not Path(ck).with_suffix(".safetensors").exists():
            # the native engine reads the weights beside the checkpoint
            export_weights(ck, Path(ck).with_suffix(".safetensors"))
        opt = RunOptions(suite="held-out", policy=policy, shield=a.shield, engine="native")
        rows = [
            evaluate(opt, m, int(k), a.instances, a.seed, a.max_steps)
            for m in a.maps.split(",")
            for k in a.agents.split(",")
        ]
        out.append({"checkpoint": ck, "shield": a.shield, "settings": rows})
        cells = "  ".join(
            f"{r['map'].removeprefix('training-')} {r['agents']}a SR {r['sr']:.3f} "
            f"SoC {r['soc']:.0f}"
            for r in rows
        )
        print(f"{ck}: {cells}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Overhead of the PettingZoo ParallelEnv (`dpcn.pettingzoo`) against the engine it
wraps (`DPCNEnv`, one env): the same random joint actions through both, the two sides
alternating in every repeat; medians of timesteps per second and agent-steps per second,
and their ratio. The ParallelEnv pays for PettingZoo's per-agent dicts (one entry per
agent for actions, observations, rewards, terminations, truncations, infos); the
engine's call is the same.

    python bench/pettingzoo_overhead.py --map random:32x32:0.2 --agents 64 --json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from dpcn.env import DPCNEnv, EnvConfig
from dpcn.pettingzoo import parallel_env


def run_pz(args, actions) -> float:
    env = parallel_env(map=args.map, agents=args.agents, max_steps=args.steps + 1, seed=1)
    env.reset()
    names = env.possible_agents
    batches = [dict(zip(names, a.tolist(), strict=True)) for a in actions]
    t0 = time.perf_counter()
    for act in batches:
        env.step(act)
    return time.perf_counter() - t0


def run_engine(args, actions) -> float:
    cfg = EnvConfig(
        map=args.map, agents=args.agents, envs=1, max_steps=args.steps + 1, mode="train", seed=1
    )
    env = DPCNEnv(cfg)
    env.reset(1)
    eye = np.eye(5, dtype=np.float32)
    t0 = time.perf_counter()
    for act in actions:
        env.probs[:] = eye[act]
        env.intend(sample=False)
        env.negotiate("max-id")
        env.step()
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--map", default="random:32x32:0.2")
    p.add_argument("--agents", type=int, default=64)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 5, (args.steps, args.agents))
    t: dict[str, list[float]] = {"pettingzoo": [], "engine": []}
    for r in range(args.repeats):
        sides = [("pettingzoo", run_pz), ("engine", run_engine)]
        for name, f in sides if r % 2 == 0 else sides[::-1]:
            t[name].append(f(args, actions))
    steps_per_s = {k: args.steps / statistics.median(v) for k, v in t.items()}
    out = {
        "map": args.map,
        "agents": args.agents,
        "steps": args.steps,
        "repeats": args.repeats,
        "timesteps_per_s": steps_per_s,
        "agent_steps_per_s": {k: v * args.agents for k, v in steps_per_s.items()},
        "overhead": steps_per_s["engine"] / steps_per_s["pettingzoo"],
    }
    if args.json:
        print(json.dumps(out))
        return
    for k, v in steps_per_s.items():
        print(f"{k:<11} {v:9.0f} timesteps/s  {v * args.agents:11.0f} agent-steps/s")
    print(f"the ParallelEnv takes {out['overhead']:.2f}x the engine's time per timestep")


if __name__ == "__main__":
    main()

"""Cost of the guided heuristic channels: `DPCNEnv.observe` with `guidance="guide"`
against the paper's channels (`"distance"`) on the same lifelong run, per agent-step.

Both envs replay the same timesteps (guided PIBT's joint moves, so the guides stay
current as in a guided run), and each timestep is observed by the two sides in turn
(alternating which goes first). Two guided numbers are printed:

* `guide_window`: the observation once the guides are up to date (the lifelong expert or
  the previous observation updated them this timestep): the channels' own cost, the
  one to compare with the paper's (target: at most 1.5x);
* `guide_with_update`: the observation that also brings the guides up to date (a
  re-planned guide per agent that got a new goal or left its guide: what a run whose
  policy is not guided PIBT pays).

Medians over the timesteps, ratios against `distance` in the same run.

    python bench/guidance_obs.py --map ../shared/mapf-benchmark/warehouse-10-20-10-2-2.map \
        --agents 192 --steps 200 --json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from dpcn.env import DPCNEnv, EnvConfig


def make(args: argparse.Namespace, guidance: str) -> DPCNEnv:
    cfg = EnvConfig(
        map=args.map,
        agents=args.agents,
        envs=args.envs,
        lifelong=True,
        max_steps=args.steps + 1,
        guidance=guidance,
        threads=args.threads,
        seed=args.seed,
    )
    env = DPCNEnv(cfg)
    env.reset(args.seed)
    return env


def timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--map", default="training-structured")
    p.add_argument("--agents", type=int, default=128)
    p.add_argument("--envs", type=int, default=4)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON line")
    args = p.parse_args()

    plain, guided, updating = (make(args, g) for g in ("distance", "guide", "guide"))
    times: dict[str, list[float]] = {"distance": [], "guide_window": [], "guide_with_update": []}
    for t in range(args.steps):
        # guided PIBT's move of this timestep (it updates the guided env's guides)
        moves = guided.expert_probs().argmax(1)
        sides = [
            ("distance", plain.observe),
            ("guide_window", guided.observe),
            ("guide_with_update", updating.observe),
        ]
        for name, observe in sides if t % 2 == 0 else sides[::-1]:
            times[name].append(timed(observe))
        np.testing.assert_array_equal(guided.obs, updating.obs)
        for env in (plain, guided, updating):
            env.probs[:] = np.eye(5, dtype=np.float32)[moves]
            env.intend(sample=False)
            env.negotiate("max-id")
            env.step(compute_rewards=False, observe=False)
    agents = plain.num_agents
    per = {k: statistics.median(v) / agents * 1e9 for k, v in times.items()}
    out = {
        "map": args.map,
        "agents": args.agents,
        "envs": args.envs,
        "steps": args.steps,
        "threads": args.threads,
        "ns_per_agent_step": per,
        "ratio_window": per["guide_window"] / per["distance"],
        "ratio_with_update": per["guide_with_update"] / per["distance"],
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"{args.map}, {args.envs} envs x {args.agents} agents, {args.steps} timesteps")
    for k, v in per.items():
        print(f"  {k:<18} {v:8.1f} ns per agent-step  ({v / per['distance']:.2f}x)")


if __name__ == "__main__":
    main()

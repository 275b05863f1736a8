"""Engine throughput of lifelong MAPF against one-shot MAPF: ``dpcn-rollout`` with a
built-in policy (greedy by default) on the same map and team, once with ``--lifelong`` (a
new goal on every arrival, its distance field searched the first time that cell is a
goal) and once without, the two alternating in every repeat; medians of agent-steps/s
(step time only, resets timed apart), their ratio (the target is >= 0.8), the lifelong
throughput, and the conflict sets per timestep of each side: greedy agents never settle
in lifelong MAPF, so its negotiation does several times the one-shot work, while
``--policy expert`` (PIBT, collision-free, no negotiation) leaves the engine's own cost.

    python bench/lifelong_engine.py --map random:32x32:0.2 --agents 128 --repeats 5
    python bench/lifelong_engine.py --map ../shared/mapf-benchmark/warehouse-10-20-10-2-2.map \
        --agents 192 --json
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def rollout(args: argparse.Namespace, lifelong: bool, seed: int) -> dict:
    cmd = [
        str(ROOT / "target" / "release" / "dpcn-rollout"),
        "--map",
        args.map,
        "--agents",
        str(args.agents),
        "--envs",
        str(args.envs),
        "--episodes",
        str(args.episodes),
        "--max-steps",
        str(args.max_steps),
        "--policy",
        args.policy,
        "--threads",
        str(args.threads),
        "--seed",
        str(seed),
        "--json",
    ]
    if lifelong:
        cmd.append("--lifelong")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--map", default="random:32x32:0.2")
    p.add_argument("--agents", type=int, default=128)
    p.add_argument("--envs", type=int, default=4)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--max-steps", type=int, default=256)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--policy", default="greedy", choices=("greedy", "expert"))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", action="store_true", help="print one final JSON line")
    args = p.parse_args()
    rates: dict[str, list[float]] = {"one-shot": [], "lifelong": []}
    throughput: list[float] = []
    sets: dict[str, list[float]] = {"one-shot": [], "lifelong": []}
    for r in range(args.repeats):
        # alternate which side runs first, so a load change hits both alike
        for lifelong in (r % 2 == 0, r % 2 == 1):
            rep = rollout(args, lifelong, seed=r)
            side = "lifelong" if lifelong else "one-shot"
            rates[side].append(rep["agent_steps_per_s"])
            sets[side].append(rep["conflict_sets_per_step"])
            if lifelong:
                throughput.append(rep["throughput"])
                assert rep["collisions"] == 0, rep
    med = {k: statistics.median(v) for k, v in rates.items()}
    ratio = med["lifelong"] / med["one-shot"]
    print(
        f"map {args.map}  agents {args.agents}  envs {args.envs}  threads {args.threads}  "
        f"policy {args.policy}"
    )
    for k, v in med.items():
        print(
            f"  {k:<9} agent_steps_per_s {v:>12.0f}  (median of {len(rates[k])})  "
            f"conflict sets/step {statistics.median(sets[k]):.1f}"
        )
    print(f"  lifelong / one-shot {ratio:.3f}   throughput {statistics.median(throughput):.3f}")
    if args.json:
        out = {
            "config": vars(args),
            "agent_steps_per_s": med,
            "ratio": ratio,
            "throughput": statistics.median(throughput),
        }
        print(json.dumps(out))


if __name__ == "__main__":
    main()

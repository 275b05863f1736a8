"""Per-timestep planning cost of the native planner's shields against pure DPCN (issue
15: ``--shield pibt`` within 1.5x of pure DPCN at 256 agents), side by side in one
process. Each repeat plays the same seeded episodes once per shield, shields in rotating
order; reports the median over repeats of the mean wall time per timestep.

    python bench/shield_cost.py --agents 256 --map random:100x100:0.15 --repeats 5
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from dpcn import _core
from dpcn.checkpoints import INTENTION, PNSE
from dpcn.env import DPCNEnv, EnvConfig


def per_step(shield: str, args: argparse.Namespace, seed: int) -> float:
    cfg = EnvConfig(
        map=args.map,
        agents=args.agents,
        envs=args.envs,
        threads=args.threads,
        max_steps=args.steps,
        episodes=args.envs,
    )
    env = DPCNEnv(cfg)
    env.reset(seed)
    weights = str(Path(INTENTION).with_suffix(".safetensors"))
    pnse = str(Path(PNSE).with_suffix(".safetensors"))
    planner = _core.NativePlanner(_core.PlannerSpec(shield=shield), weights, pnse)
    steps, total, shield_call = 0, 0.0, 0.0
    while env.active.any() and steps < args.steps:
        t0 = time.perf_counter()
        env.step_native(planner, observe=False)
        total += time.perf_counter() - t0
        steps += 1
        if shield == "none":
            # The PIBT shield's own work at this configuration (greedy p_i in place of
            # the network's, sampled order): the planning cost the shield adds.
            probs = env.greedy_probs()
            t1 = time.perf_counter()
            env.shield_probs("pibt-sample", probs)
            shield_call += time.perf_counter() - t1
    if shield == "none":
        PIBT_CALL.append(shield_call / max(steps, 1))
    return total / max(steps, 1)


PIBT_CALL: list[float] = []


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--map", default="random:100x100:0.15")
    p.add_argument("--agents", type=int, default=256)
    p.add_argument("--envs", type=int, default=1)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--steps", type=int, default=64, help="timesteps per episode measured")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--shields", default="none,pibt,pibt-sample")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    shields = args.shields.split(",")
    times: dict[str, list[float]] = {s: [] for s in shields}
    for r in range(args.repeats):
        for k in range(len(shields)):
            s = shields[(k + r) % len(shields)]
            times[s].append(per_step(s, args, seed=r))
    med = {s: statistics.median(v) for s, v in times.items()}
    out = {
        "config": vars(args),
        "ms_per_step": {s: 1e3 * m for s, m in med.items()},
        "ratio_to_none": {s: m / med["none"] for s, m in med.items()} if "none" in med else {},
        "pibt_shield_call_ms": 1e3 * statistics.median(PIBT_CALL) if PIBT_CALL else None,
    }
    if args.json:
        print(json.dumps(out))
    else:
        for s in shields:
            ratio = out["ratio_to_none"].get(s, float("nan"))
            print(f"{s:12s} {1e3 * med[s]:8.2f} ms/step  x{ratio:.3f}")
        if PIBT_CALL:
            print(f"the PIBT shield call alone: {out['pibt_shield_call_ms']:.4f} ms/step")


if __name__ == "__main__":
    main()

"""`dpcn bench env`'s dpcn side (uniform random p_i through `DPCNEnv.step_fused` from
Python) beside the engine alone (`dpcn-rollout --policy random` and `--policy greedy`) on
its 8a_40x40_d30 config, in one run, alternating; medians.

    python bench/env_vs_rollout.py --threads 2 --repeats 5
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROLLOUT = REPO / "target" / "release" / "dpcn-rollout"


def rollout(policy: str, threads: int, envs: int, seed: int) -> dict:
    episodes = envs * (20 if policy == "random" else 200)
    cmd = [str(ROLLOUT), "--envs", str(envs), "--agents", "8", "--map", "random:40x40:0.3"]
    cmd += ["--threads", str(threads), "--episodes", str(episodes), "--policy", policy]
    out = subprocess.run([*cmd, "--seed", str(seed), "--json"], capture_output=True, text=True)
    d = json.loads(out.stdout.strip().splitlines()[-1])
    with_resets = d["agent_steps"] / (
        d["step_seconds"] + d["reset_ms_mean"] * d["instances"] / 1e3 / threads
    )
    return {"steps": d["agent_steps_per_s"], "with_resets": with_resets}


def main() -> int:
    from dpcn.eval.bench import CONFIGS, dpcn_throughput

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--agent-steps", type=int, default=1_000_000)
    args = ap.parse_args()
    cfg = CONFIGS[0]
    reps: dict[str, list[float]] = {}
    for r in range(args.repeats):
        py = dpcn_throughput(cfg, args.envs, args.threads, 42 + r, args.agent_steps, 1)
        reps.setdefault("python_random", []).append(py["agent_steps_per_s"])
        reps.setdefault("python_random_with_resets", []).append(py["agent_steps_per_s_with_resets"])
        for p in ("random", "greedy"):
            d = rollout(p, args.threads, args.envs, 42 + r)
            reps.setdefault(f"rollout_{p}", []).append(d["steps"])
            reps.setdefault(f"rollout_{p}_with_resets", []).append(d["with_resets"])
    med = {k: statistics.median(v) for k, v in reps.items()}
    med["python_over_rollout_random"] = med["python_random"] / med["rollout_random"]
    med["python_over_rollout_greedy"] = med["python_random"] / med["rollout_greedy"]
    json.dump(
        {"threads": args.threads, "envs": args.envs, "medians": med, "repeats": reps},
        sys.stdout,
        indent=1,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())

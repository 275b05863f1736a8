"""Forward-pass time of the intention network per timestep (the learned intentions' target).

Times one batched forward (all agents of all envs) for each size and batch shape,
median of several repeats, with torch's thread count given. Prints a table and, with
--json, one JSON line.

    python bench/intention_forward.py --threads 1 --json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

from dpcn.nets.intention import (
    SIZES,
    AgentLayout,
    IntentionNet,
    count_parameters,
    flops_per_agent_step,
)

SHAPES = [
    ("1 env x 256 agents", 1, 256),
    ("16 envs x 8 agents", 16, 8),
    ("2 envs x 256 agents", 2, 256),
]


def time_forward(net: IntentionNet, envs: int, agents: int, repeats: int) -> float:
    a = envs * agents
    layout = AgentLayout.from_offsets([i * agents for i in range(envs + 1)])
    obs, vec = torch.rand(a, 8, 3, 3), torch.rand(a, 11)
    state = net.initial_state(a)
    times = []
    with torch.no_grad():
        for _ in range(5):
            net(obs, vec, state, layout)
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(10):
                net(obs, vec, state, layout)
            times.append((time.perf_counter() - t0) / 10)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--sizes", default="small,paper")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for size in args.sizes.split(","):
        net = IntentionNet(SIZES[size]).eval()
        for name, e, n in SHAPES:
            ms = time_forward(net, e, n, args.repeats) * 1e3
            rows.append(
                {
                    "size": size,
                    "shape": name,
                    "agents": e * n,
                    "ms_per_step": ms,
                    "agent_steps_per_s": e * n / ms * 1e3,
                    "parameters": count_parameters(net),
                    "flops_per_agent_step": flops_per_agent_step(SIZES[size], n),
                }
            )
            print(f"{size:6s} {name:22s} {ms:8.2f} ms/step  {e * n / ms * 1e3:10.0f} agent-steps/s")
    if args.json:
        print(json.dumps({"threads": args.threads, "rows": rows}))


if __name__ == "__main__":
    main()

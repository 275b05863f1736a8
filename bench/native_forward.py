"""Stage-1 collection's forward pass: the student's torch forward (no grad, all agents of
all envs in one batch) against `NativeIntention.forward_world` in Rust (envs in parallel
on the world's threads), side by side in one process, alternating, medians.

Both read the same observations and produce logits, value, c_i and the new (h, c, m);
the native side writes them into NumPy buffers the trainer owns. Reports microseconds
per call per wall second and per CPU second of this process (all threads).

    python bench/native_forward.py --threads 2 --json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from dpcn import _core
from dpcn.checkpoints import INTENTION
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.nets.intention import AgentLayout, load_checkpoint

SHAPES = [(16, 8), (16, 32), (16, 64), (64, 8)]


def timed(fn, calls: int) -> tuple[float, float]:
    fn()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls, (time.process_time() - c0) / calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--map", default="random:40x40:0.3")
    ap.add_argument("--threads", type=int, default=2, help="core threads (native side)")
    ap.add_argument("--torch-threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=50, help="forward calls per repeat")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.torch_threads)
    net, _ = load_checkpoint(INTENTION)
    native = _core.NativeIntention(str(INTENTION.with_suffix(".safetensors")))
    rows = []
    for envs, agents in SHAPES:
        env = DPCNEnv(
            EnvConfig(map=args.map, agents=agents, envs=envs, threads=args.threads, seed=0)
        )
        env.reset(0)
        a = env.num_agents
        layout = AgentLayout.from_offsets(env.agent_offsets)
        state = net.initial_state(a)
        h, c, m = (s.numpy().copy() for s in state)
        logits, value = np.zeros((a, 5), np.float32), np.zeros(a, np.float32)
        hidden = np.zeros((a, native.lstm), np.float32)

        def torch_fw(state=state, layout=layout, env=env):
            with torch.no_grad():
                net(env.obs_t, env.vec_t, state, layout)

        def native_fw(env=env, h=h, c=c, m=m, logits=logits, value=value, hidden=hidden):
            native.forward_world(env._world, env.obs, env.vec, h, c, m, logits, value, hidden)

        tw, tc, nw, nc = [], [], [], []
        for _ in range(args.repeats):
            w, cpu = timed(torch_fw, args.calls)
            tw.append(w)
            tc.append(cpu)
            w, cpu = timed(native_fw, args.calls)
            nw.append(w)
            nc.append(cpu)
        med = statistics.median
        rows.append(
            {
                "shape": f"{envs} envs x {agents} agents",
                "torch_us": med(tw) * 1e6,
                "native_us": med(nw) * 1e6,
                "ratio": med(tw) / med(nw),
                "torch_cpu_us": med(tc) * 1e6,
                "native_cpu_us": med(nc) * 1e6,
                "cpu_ratio": med(tc) / med(nc),
            }
        )
    table = Table(title=f"stage-1 forward per call, {args.map} (median)")
    for col in (
        "shape",
        "torch us",
        "native us",
        "ratio",
        "torch cpu-us",
        "native cpu-us",
        "ratio",
    ):
        table.add_column(col)
    for r in rows:
        table.add_row(
            r["shape"],
            f"{r['torch_us']:.0f}",
            f"{r['native_us']:.0f}",
            f"{r['ratio']:.1f}x",
            f"{r['torch_cpu_us']:.0f}",
            f"{r['native_cpu_us']:.0f}",
            f"{r['cpu_ratio']:.1f}x",
        )
    Console().print(table)
    if args.json:
        meta = vars(args)
        print(json.dumps({"meta": meta, "rows": rows}))


if __name__ == "__main__":
    main()

"""The full DPCN planner (shipped intention network + PNSE, test mode) driven from
Python with torch against the same planner in Rust (``NativePlanner``), side by side in
one process, alternating the two engines on each repeat (the native engine's targets).

Counts agent-steps per second over step time: every agent of every active env at every
timestep, per second of wall time and per second of this process's CPU time (all its
threads). On a shared, oversubscribed machine the wall-time ratio understates what the
multithreaded native path does with cores of its own; the CPU-time ratio is the work each
engine spends per agent-step, which contention barely moves. Prints a rich table and,
with --json, one JSON object.

    python bench/native_vs_torch.py --repeats 5 --steps 64 --json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch
from rich.console import Console
from rich.table import Table

from dpcn import _core
from dpcn.checkpoints import INTENTION, PNSE
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.nets.intention import IntentionPolicy, load_checkpoint
from dpcn.nets.pnse import PNSEWinner
from dpcn.nets.pnse import load_checkpoint as load_pnse

CONFIGS = [
    ("2 envs x 256 agents, 100x100, 15%", "random:100x100:0.15", 2, 256),
    ("16 envs x 64 agents, 40x40, 30%", "random:40x40:0.3", 16, 64),
]


def make_env(spec: str, envs: int, agents: int, threads: int) -> DPCNEnv:
    return DPCNEnv(
        EnvConfig(map=spec, agents=agents, envs=envs, mode="test", threads=threads, seed=0)
    )


def run_torch(spec, envs, agents, steps, threads) -> float:
    env = make_env(spec, envs, agents, threads)
    net, _ = load_checkpoint(INTENTION)
    pnse, _ = load_pnse(PNSE)
    policy = IntentionPolicy(net, env)
    winner = PNSEWinner(pnse, env, policy)
    env.reset(0)
    done_steps, t, cpu = 0, 0.0, 0.0
    for _ in range(steps):
        active = int(env.active.sum()) if hasattr(env, "active") else envs
        t0, c0 = time.perf_counter(), time.process_time()
        probs, _ = policy.act(env)
        env.intend(probs, True)
        env.negotiate(winner)
        env.step(compute_rewards=False)
        policy.reset_done(env.dones)
        t += time.perf_counter() - t0
        cpu += time.process_time() - c0
        done_steps += active * agents
    return done_steps / t, done_steps / cpu


def run_native(spec, envs, agents, steps, threads) -> float:
    env = make_env(spec, envs, agents, threads)
    planner = _core.NativePlanner(
        _core.PlannerSpec(),
        str(INTENTION.with_suffix(".safetensors")),
        str(PNSE.with_suffix(".safetensors")),
    )
    env.reset(0)
    done_steps, t, cpu = 0, 0.0, 0.0
    for _ in range(steps):
        active = int(env.active.sum()) if hasattr(env, "active") else envs
        t0, c0 = time.perf_counter(), time.process_time()
        env.step_native(planner, observe=False)
        t += time.perf_counter() - t0
        cpu += time.process_time() - c0
        done_steps += active * agents
    return done_steps / t, done_steps / cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=128, help="timesteps per run")
    ap.add_argument("--threads", type=int, default=2, help="core threads (both engines)")
    ap.add_argument("--torch-threads", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.torch_threads)
    rows = []
    for name, spec, envs, agents in CONFIGS:
        tr, nt = [], []
        for _ in range(args.repeats):
            tr.append(run_torch(spec, envs, agents, args.steps, args.threads))
            nt.append(run_native(spec, envs, agents, args.steps, args.threads))
        t, n = statistics.median(r[0] for r in tr), statistics.median(r[0] for r in nt)
        tc, nc = statistics.median(r[1] for r in tr), statistics.median(r[1] for r in nt)
        rows.append(
            {
                "config": name,
                "torch_agent_steps_per_s": t,
                "native_agent_steps_per_s": n,
                "ratio": n / t,
                "torch_agent_steps_per_cpu_s": tc,
                "native_agent_steps_per_cpu_s": nc,
                "cpu_ratio": nc / tc,
                "torch_runs": [r[0] for r in tr],
                "native_runs": [r[0] for r in nt],
            }
        )
    table = Table(title="full DPCN planner: agent-steps per second (median)")
    for c in ("config", "torch /s", "native /s", "ratio", "torch /cpu-s", "native /cpu-s", "ratio"):
        table.add_column(c)
    for r in rows:
        table.add_row(
            r["config"],
            f"{r['torch_agent_steps_per_s']:.3g}",
            f"{r['native_agent_steps_per_s']:.3g}",
            f"{r['ratio']:.1f}x",
            f"{r['torch_agent_steps_per_cpu_s']:.3g}",
            f"{r['native_agent_steps_per_cpu_s']:.3g}",
            f"{r['cpu_ratio']:.1f}x",
        )
    Console().print(table)
    if args.json:
        meta = {
            "steps": args.steps,
            "threads": args.threads,
            "torch_threads": args.torch_threads,
            "repeats": args.repeats,
        }
        print(json.dumps({"meta": meta, "rows": rows}))


if __name__ == "__main__":
    main()

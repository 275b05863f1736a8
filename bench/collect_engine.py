"""Stage-1 throughput with the student's forward in torch or in Rust (`--collect-engine`):
`dpcn train intention` (behaviour cloning of PIBT) runs for a fixed wall time
per (configuration, engine, repeat), engines alternating, in one script; medians over
the iterations after the first of every repeat (agent-steps/s, collect_s, update_s from
metrics.csv).

    python bench/collect_engine.py --seconds 30 --repeats 2 --configs 0,1 --json

`--in-process` instead times, in this process, one rollout of 64 steps with each engine
and then the same update windows (replay + backward, no optimizer step) after it,
engines alternating, in wall and CPU seconds: whether an engine changes the update's
cost, apart from the machine's load.

    python bench/collect_engine.py --in-process --agents 32 --repeats 4
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

CONFIGS = {
    "defaults (16 envs x 8, 2 epochs)": [],
    "64 envs x 8, 1 epoch": ["--envs", "64", "--update-epochs", "1"],
    "16 envs x 32, 1 epoch": ["--agents", "32", "--update-epochs", "1"],
}
ENGINES = ("torch", "native")


def run(flags: list[str], engine: str, seconds: float, out: Path) -> list[dict]:
    cmd = [
        sys.executable,
        "-m",
        "dpcn.cli",
        "train",
        "intention",
        "--imitation-share",
        "1.0",
        "--time-limit-min",
        str(seconds / 60),
        "--total-agent-steps",
        "100000000",
        "--seed",
        "1",
        "--checkpoint-every",
        "100000",
        "--out",
        str(out),
        "--collect-engine",
        engine,
        *flags,
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    with open(out / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))[1:]  # the first iteration warms up


def summary(rows: list[dict]) -> dict:
    med = lambda k: statistics.median(float(r[k]) for r in rows)  # noqa: E731
    return {
        "iterations": len(rows),
        "agent_steps_per_s": med("agent_steps_per_s"),
        "collect_s": med("collect_s"),
        "update_s": med("update_s"),
    }


def in_process(agents: int, envs: int, repeats: int) -> list[dict]:
    import numpy as np
    import torch

    from dpcn.nets.intention import SIZES, AgentLayout, IntentionNet
    from dpcn.train.config import PPOArgs
    from dpcn.train.ppo import Rollout, agents_of, collect, make_env, replay
    from dpcn.train.student import make_student

    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = IntentionNet(SIZES["small"])
    env = make_env(PPOArgs(agents=agents, envs=envs, seed=1))
    env.reset(1)
    ro = Rollout.allocate(64, env, net)
    students = {e: make_student(e, net, env) for e in ENGINES}
    state, starts = net.initial_state(env.num_agents), torch.ones(env.num_agents)
    half = torch.arange(envs // 2)
    idx = agents_of(env, half)
    layout = AgentLayout.from_offsets(np.arange(len(half) + 1) * agents)
    rows = []
    for rep in range(repeats):
        for e, student in students.items():
            t, c = time.perf_counter(), time.process_time()
            state, starts, _ = collect(
                env,
                student,
                ro,
                state,
                starts,
                imitate=True,
                teacher_drives=True,
                labelled=True,
                teacher="pibt",
                gen=torch.Generator().manual_seed(rep),
            )
            collect_wall, collect_cpu = time.perf_counter() - t, time.process_time() - c
            t, c = time.perf_counter(), time.process_time()
            for w in range(0, 64, 16):
                st0 = tuple(b[w, idx] for b in ro.stored)
                win = slice(w, w + 16)
                logits, _ = replay(
                    net, ro.obs[win, idx], ro.vec[win, idx], ro.starts[win, idx], st0, layout
                )
                logits.sum().backward()
            rows.append(
                {
                    "engine": e,
                    "repeat": rep,
                    "collect_wall_s": collect_wall,
                    "collect_cpu_s": collect_cpu,
                    "update_wall_s": time.perf_counter() - t,
                    "update_cpu_s": time.process_time() - c,
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=45.0, help="wall time per run")
    ap.add_argument("--repeats", type=int, default=2, help="runs per engine, alternating")
    ap.add_argument("--configs", default=",".join(str(i) for i in range(len(CONFIGS))))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--in-process", action="store_true", help="see above")
    ap.add_argument("--agents", type=int, default=32, help="--in-process: agents per env")
    ap.add_argument("--envs", type=int, default=16, help="--in-process: envs")
    args = ap.parse_args()
    if args.in_process:
        rows = in_process(args.agents, args.envs, args.repeats)
        table = Table(title=f"{args.envs} envs x {args.agents}: one rollout, then the update")
        for col in ("engine", "collect wall s", "collect CPU s", "update wall s", "update CPU s"):
            table.add_column(col)
        for e in ENGINES:
            mine = [r for r in rows if r["engine"] == e]
            keys = ("collect_wall_s", "collect_cpu_s", "update_wall_s", "update_cpu_s")
            table.add_row(e, *(f"{statistics.median(r[k] for r in mine):.3f}" for k in keys))
        Console().print(table)
        if args.json:
            print(json.dumps({"meta": vars(args), "rows": rows}))
        return
    names = [list(CONFIGS)[int(i)] for i in args.configs.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, name in enumerate(names):
            its: dict[str, list[dict]] = {e: [] for e in ENGINES}
            for rep in range(args.repeats):
                for e in ENGINES:
                    its[e] += run(CONFIGS[name], e, args.seconds, Path(tmp) / f"{i}-{e}-{rep}")
            rows.append({"configuration": name, **{e: summary(its[e]) for e in ENGINES}})
    table = Table(
        title=f"stage-1 imitation, {args.repeats} x {args.seconds:.0f} s per engine (medians)"
    )
    for col in ("configuration", "engine", "agent-steps/s", "collect s", "update s", "ratio"):
        table.add_column(col)
    for r in rows:
        for e in ENGINES:
            x = r[e]
            ratio = x["agent_steps_per_s"] / r["torch"]["agent_steps_per_s"]
            table.add_row(
                r["configuration"],
                e,
                f"{x['agent_steps_per_s']:.3g}",
                f"{x['collect_s']:.3f}",
                f"{x['update_s']:.3f}",
                f"{ratio:.2f}x",
            )
    Console().print(table)
    if args.json:
        print(json.dumps({"meta": vars(args), "rows": rows}))


if __name__ == "__main__":
    main()

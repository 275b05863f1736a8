"""`dpcn bench env`: dpcn env throughput beside POGEMA's on the same configs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from dpcn import argtypes
from dpcn.commands.flags import add_threads_argument


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser("bench", help="time the engine beside POGEMA (dpcn bench env)")
    sub = p.add_subparsers(dest="bench", required=True, metavar="WHAT")
    e = sub.add_parser(
        "env",
        help="env agent-steps/s beside POGEMA's (random actions, 3x3 view)",
        description=(
            "Env throughput with uniformly random actions and a 3x3 view on 8 agents 40x40 "
            "30% and 256 agents 100x100 15%: dpcn (step_fused, max-id negotiation, one env "
            "and --envs batched envs) beside POGEMA 1.4.0 run as a subprocess in its own "
            "virtualenv. Create that once with `bash bench/pogema/setup.sh` (.venv-pogema); "
            "without it dpcn is reported alone."
        ),
    )
    e.add_argument(
        "--envs",
        type=argtypes.positive,
        default=16,
        help="envs of the batched dpcn world (default 16)",
    )
    add_threads_argument(e)
    e.add_argument("--seed", type=argtypes.seed, default=42)
    e.add_argument(
        "--agent-steps",
        type=argtypes.int_in(1, argtypes.SEED_MAX),
        default=2_000_000,
        help="dpcn agent-steps per repeat (default 2e6)",
    )
    e.add_argument("--repeats", type=argtypes.positive, default=3, help="repeats per side (median)")
    e.add_argument("--no-pogema", action="store_true", help="skip POGEMA")
    e.add_argument(
        "--pogema-python",
        metavar="PATH",
        help="python of the POGEMA venv (default: .venv-pogema/bin/python)",
    )
    e.add_argument("--json", action="store_true", help="print the result as one JSON object")
    e.set_defaults(func=run_env)
    return p


def run_env(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from dpcn.eval.bench import POGEMA_PYTHON, run_bench

    console = Console(stderr=args.json)
    res = run_bench(
        envs=args.envs,
        threads=args.threads,
        seed=args.seed,
        agent_steps=args.agent_steps,
        repeats=args.repeats,
        pogema=not args.no_pogema,
        pogema_python=Path(args.pogema_python) if args.pogema_python else POGEMA_PYTHON,
        log=lambda m: console.print(f"[dim]{m}[/dim]"),
    )
    if args.json:
        print(json.dumps(res))
        return 0
    t = Table(title=f"env throughput, agent-steps/s (dpcn batched: {args.envs} envs)")
    for c in ("config", "dpcn", "dpcn 1 env", "POGEMA", "ratio", "ratio 1 env"):
        t.add_column(c, justify="left" if c == "config" else "right")

    def f(v: float | None, fmt: str = ",.0f") -> str:
        return "-" if v is None else format(v, fmt)

    for c in res["configs"]:
        t.add_row(
            c["name"],
            f(c["dpcn_agent_steps_per_s"]),
            f(c["dpcn_1env_agent_steps_per_s"]),
            f(c["pogema_agent_steps_per_s"]),
            f(c["ratio"], ".1f") + ("x" if c["ratio"] else ""),
            f(c["ratio_1env"], ".1f") + ("x" if c["ratio_1env"] else ""),
        )
    console.print(t)
    if res["pogema_note"]:
        console.print(res["pogema_note"])
    return 0

"""`dpcn eval`: run an evaluation suite (appendix D) and report SR/ET/EL/TM."""

from __future__ import annotations

import argparse
import datetime
import time
from typing import Any

from dpcn.eval import EvalError
from dpcn.eval.suites import SUITES

WINNER_HELP = (
    "winner rule of a conflict set: pnse (the learned pointer network, the paper's DPCN; "
    "needs a learned policy), max-id (highest agent id, the paper's 'DPCN-without-PNSE'), "
    "hr (agents in view / distance to goal, 'DPCN-with-HR'), random (seeded). "
    "Default: pnse with the shipped checkpoints (the full DPCN), max-id if none ships"
)


def default_planner(policy: str | None, winner: str | None) -> tuple[str, str]:
    """No planner flags: the full DPCN (shipped intention network + PNSE) when the
    package ships both checkpoints; otherwise the best that ships."""
    from dpcn.checkpoints import INTENTION, PNSE

    if policy is None:
        policy = "learned" if INTENTION.is_file() else "greedy"
    if winner is None:
        winner = "pnse" if policy not in ("greedy", "lacam") and PNSE.is_file() else "max-id"
    return policy, winner


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    suites = "; ".join(f"{s.name}: {s.description}" for s in SUITES.values())
    p = subparsers.add_parser(
        "eval",
        help="run an evaluation suite (the paper's protocol) and report SR/ET/EL/TM",
        description=(
            "Run every instance of a suite's settings through the batched env and report "
            "SR, ET, EL, TM (DESIGN §6) beside the paper's DPCN figures. Instances are a "
            "pure function of (suite, setting, index, seed). Suites: " + suites
        ),
    )
    p.add_argument(
        "--suite", default="quick", choices=list(SUITES), help="suite to run (default: quick)"
    )
    p.add_argument(
        "--settings",
        metavar="A,B,...",
        help="comma list of setting names to run (default: all of the suite)",
    )
    p.add_argument(
        "--instances",
        type=int,
        metavar="N",
        help="run the first N instances of each setting (benchmark: at most 25)",
    )
    p.add_argument("--seed", type=int, default=0, help="suite seed (default: 0)")
    p.add_argument(
        "--policy",
        default=None,
        metavar="greedy|lacam|learned|checkpoint:PATH",
        help="intention policy: greedy (built-in, on the heuristic channels), lacam (the "
        "core's complete LaCAM planner, its plans executed through the same negotiation), "
        "learned (the "
        "intention network shipped with the package) or checkpoint:PATH (one you trained "
        "with `dpcn train intention`). Default: learned when the package ships it",
    )
    p.add_argument(
        "--lacam-seconds",
        type=float,
        default=10.0,
        metavar="S",
        help="--policy lacam: time budget of one LaCAM plan in seconds (default: 10)",
    )
    p.add_argument(
        "--winner", default=None, choices=["pnse", "max-id", "hr", "random"], help=WINNER_HELP
    )
    p.add_argument(
        "--pnse",
        default=None,
        metavar="PATH",
        help="PNSE checkpoint for --winner pnse (default: the one shipped with the package)",
    )
    p.add_argument(
        "--mode",
        default="test",
        choices=["test", "train"],
        help="test: losers re-sample (the paper's evaluation); train: losers stay",
    )
    p.add_argument(
        "--argmax", action="store_true", help="take argmax intentions instead of sampling from p_i"
    )
    p.add_argument(
        "--threads",
        type=int,
        default=0,
        help="worker threads of the core (default 0: one per core)",
    )
    p.add_argument(
        "--envs",
        type=int,
        default=16,
        help="envs run in lockstep per setting (default 16, capped at the "
        "instance count); ET is amortized over them (see docs/eval.md)",
    )
    p.add_argument(
        "--maps",
        metavar="DIR",
        help="MovingAI MAPF benchmark directory (default: $DPCN_MAPS, else "
        "../shared/mapf-benchmark)",
    )
    p.add_argument("--json", metavar="FILE", help="write the JSON result here")
    p.add_argument("--csv", metavar="FILE", help="write one CSV row per setting here")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from dpcn.eval.report import benchmark_table, results_table
    from dpcn.eval.results import make_result, run_command, versions, write_csv, write_json
    from dpcn.eval.runner import RunOptions, check_options, run_setting
    from dpcn.eval.suites import get_suite, parse_settings, select_settings

    console = Console()
    if not console.is_terminal:
        console = Console(width=200)  # logs and pipes: keep the wide table on one line
    args.policy, args.winner = default_planner(args.policy, args.winner)
    try:
        opt = RunOptions(
            suite=args.suite,
            seed=args.seed,
            policy=args.policy,
            winner=args.winner,
            mode=args.mode,
            threads=args.threads,
            envs=args.envs,
            sample=not args.argmax,
            maps=args.maps,
            pnse=args.pnse,
            lacam_seconds=args.lacam_seconds,
        )
        check_options(opt)
        suite = get_suite(args.suite)
        settings = select_settings(suite, parse_settings(args.settings), args.instances)
        config: dict[str, Any] = {
            "suite": suite.name,
            "seed": args.seed,
            "policy": args.policy,
            "winner": args.winner,
            "pnse": args.pnse,
            "mode": args.mode,
            "threads": args.threads,
            "threads_used": None,
            "envs": args.envs,
            "sample": not args.argmax,
            "fov": opt.fov,
            "instances": args.instances,
            "settings": parse_settings(args.settings),
            "maps": args.maps,
            "command": run_command(),
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "versions": versions(),
        }
        records = []
        t0 = time.perf_counter()
        with Progress(
            TextColumn("{task.description:<28}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
            disable=args.quiet,
        ) as progress:
            for s in settings:
                rec = run_setting(s, opt, progress)
                threads_used = rec.pop("threads_used", None)
                if threads_used is not None:
                    config["threads_used"] = threads_used
                records.append(rec)
        config["total_wall_s"] = time.perf_counter() - t0
    except EvalError as e:
        console.print(f"[red]error:[/red] {e}")
        return 2
    result = make_result(config, records)
    console.print(results_table(result))
    bt = benchmark_table(result)
    if bt is not None:
        console.print(bt)
    collisions = sum(r["collisions"] for r in records)
    if collisions:
        console.print(f"[red]executed collisions: {collisions} (must be 0)[/red]")
    console.print(f"total {config['total_wall_s']:.1f} s for {len(records)} settings")
    if args.json:
        write_json(args.json, result)
        console.print(f"wrote {args.json}")
    if args.csv:
        write_csv(args.csv, result)
        console.print(f"wrote {args.csv}")
    return 1 if collisions else 0

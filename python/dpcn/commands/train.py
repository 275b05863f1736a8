"""``dpcn train intention`` (stage 1: PPO with imitation of a teacher, PIBT or LaCAM) and
``dpcn train pnse`` (stage 2: PNSE by REINFORCE with eq. C6, the intention net frozen)."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from dpcn import argtypes

#: The stage commands' descriptions: their flags are their dataclass's fields (tyro).
INTENTION = (
    "Stage 1: train the intention network with PPO, a share of the iterations imitating "
    "a teacher in the core (--teacher pibt or lacam). Writes metrics.csv, args.json and "
    "checkpoints to --out.\n\n"
    "Example: dpcn train intention --time-limit-min 10 --out runs/small"
)
PNSE = (
    "Stage 2: train PNSE by REINFORCE with the shared return of eq. C6 (team discounted "
    "return / number of super-agents), the intention network frozen (--intention CKPT; "
    "default: the shipped one). Writes metrics.csv, args.json and checkpoints to --out.\n\n"
    "Example: dpcn train pnse --intention runs/small/final.pt --out runs/pnse"
)


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "train",
        help="train the networks (stage 1: intention, stage 2: pnse)",
        description="Train DPCN's networks. Stage 1: `dpcn train intention` trains the "
        "intention network by PPO with imitation of a teacher (PIBT or LaCAM); stage 2: "
        "`dpcn train pnse` trains PNSE on top of it (docs/training.md). Run "
        "`dpcn train STAGE --help` for a stage's flags.",
    )
    sub = p.add_subparsers(dest="stage", metavar="STAGE", required=True)
    # The stages hand their flags (and --help) to tyro, which reads them off PPOArgs /
    # ReinforceArgs: argparse only routes here (cli.main passes the rest on as `flags`).
    pi = sub.add_parser(
        "intention", help="stage 1: the intention network (PPO + imitation)", add_help=False
    )
    pi.set_defaults(func=run_intention, takes_flags=True)
    pp = sub.add_parser(
        "pnse", help="stage 2: PNSE (REINFORCE, intention network frozen)", add_help=False
    )
    pp.set_defaults(func=run_pnse, takes_flags=True)
    pc = sub.add_parser(
        "curve",
        help="learning curve of a stage-1 run (re-evaluates its checkpoints)",
        description="Evaluate every ckpt_*.pt of a stage-1 run directory on fixed ablation "
        "instances (test mode, max-id) and plot SR against agent-steps beside the training "
        "reward. Example: dpcn train curve runs/intention --out docs/learning_curve.png",
    )
    pc.add_argument("run_dir", help="directory written by `dpcn train intention`")
    pc.add_argument("--out", default="learning_curve.png", help="PNG to write")
    pc.add_argument(
        "--settings",
        default="8a_40x40_d30,32a_40x40_d30",
        help="ablation settings to evaluate on (comma list)",
    )
    pc.add_argument("--instances", type=argtypes.positive, default=40, help="instances per setting")
    pc.add_argument("--json", default=None, help="also write the points as JSON")
    pc.add_argument(
        "--every", type=argtypes.positive, default=1, help="evaluate every K-th checkpoint"
    )
    pc.add_argument(
        "--seed",
        type=argtypes.seed,
        default=1,
        help="suite seed of the instances (default 1: not the seed 0 of reports)",
    )
    pc.set_defaults(func=run_curve)


def main_rank() -> bool:
    """Under torchrun only rank 0 prints (the trainers log and checkpoint there too)."""
    return os.environ.get("RANK", "0") == "0"


def run_intention(ns: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from dpcn.train.common import stop_on_sigint
    from dpcn.train.config import PPOArgs, from_cli

    args = from_cli(PPOArgs, ns.flags, "dpcn train intention", INTENTION)
    from dpcn.train.ppo import train  # torch, after --help and bad flags are answered

    console = Console(quiet=not main_rank())
    table = Table(title="stage 1: intention network", show_header=False)
    for k, v in vars(args).items():
        table.add_row(k, str(v))
    console.print(table)
    with Progress(
        TextColumn("[bold]train"),
        BarColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=console,
    ) as prog:
        task = prog.add_task("", total=args.total_agent_steps)

        def update(row: dict) -> None:
            prog.update(
                task,
                completed=row["agent_steps"],
                description=(
                    f"it {row['iteration']} {row['kind'][:3]} eps {row['episodes']} "
                    + (
                        f"thr {row['throughput']:.2f} "
                        if "throughput" in row
                        else f"SR {row['sr']:.2f} "
                    )
                    + f"r {row['reward']:.3f} il {row['il_loss']:.3f} "
                    f"pg {row['pg_loss']:.3f} v {row['v_loss']:.2f} "
                    f"{row['agent_steps_per_s']:.0f} a-s/s"
                ),
            )

        with stop_on_sigint():
            result = train(args, progress=update)
    console.print(
        f"done: {result['iterations']} iterations, {result['agent_steps']} "
        f"agent-steps; checkpoint {result['checkpoint']}"
    )
    return resume_hint(console, result, "intention")


def run_pnse(ns: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from dpcn.train.common import stop_on_sigint
    from dpcn.train.config import ReinforceArgs, from_cli

    args = from_cli(ReinforceArgs, ns.flags, "dpcn train pnse", PNSE)
    from dpcn.train.reinforce import train

    console = Console(quiet=not main_rank())
    with Progress(
        TextColumn("[bold]pnse"),
        BarColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=console,
    ) as prog:
        task = prog.add_task("", total=args.total_updates)

        def update(row: dict) -> None:
            prog.update(
                task,
                completed=row["update"],
                description=(
                    f"upd {row['update']} SR {row['sr']:.2f} R {row['team_return']:.1f} "
                    f"dec {row['decisions']} loss {row['loss']:.3f} H {row['entropy']:.3f}"
                ),
            )

        with stop_on_sigint():
            result = train(args, progress=update)
    console.print(f"done: {result['updates']} updates; checkpoint {result['checkpoint']}")
    return resume_hint(console, result, "pnse")


def resume_hint(console: Any, result: dict, stage: str) -> int:
    """After a Ctrl-C that the trainer honoured: how to go on. Exit code 130 then, as
    for any interrupted command; 0 for a finished run."""
    if not result.get("interrupted") or result.get("checkpoint") is None:
        return 0
    flags = list(sys.argv[3:]) if sys.argv[1:3] == ["train", stage] else []
    # Drop an earlier --resume (and its value) so the hint has exactly one.
    kept, skip = [], False
    for a in flags:
        if skip:
            skip = False
        elif a == "--resume":
            skip = True
        elif not a.startswith("--resume="):
            kept.append(a)
    command = " ".join(["dpcn train", stage, *kept, "--resume", result["checkpoint"]])
    console.print(
        f"interrupted: saved {result['checkpoint']}; continue the run with\n  {command}",
        highlight=False,
        soft_wrap=True,
    )
    return 130


def run_curve(ns: argparse.Namespace) -> int:
    from rich.console import Console

    from dpcn.eval.curve import main

    console = Console()
    rows = main(
        ns.run_dir,
        ns.out,
        ns.settings.split(","),
        ns.instances,
        ns.json,
        progress=lambda r: console.print(r),
        every=ns.every,
        seed=ns.seed,
    )
    console.print(f"{len(rows)} checkpoints; wrote {ns.out}")
    return 0

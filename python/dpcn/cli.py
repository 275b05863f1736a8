"""The ``dpcn`` command line: a table of contents of subcommands.

Each module in ``COMMANDS`` exposes ``add_parser(subparsers)``, which registers its
subcommand and sets ``func`` (args -> exit code). Add a command by adding its module.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = [
    "dpcn.commands.rollout",  # dpcn rollout: headless runs of the env from Python
    "dpcn.commands.instances",  # dpcn instances export: .map + .scen files
    "dpcn.commands.eval",  # dpcn eval: the paper's evaluation suites
    "dpcn.commands.solve",  # dpcn solve: one instance -> plan, metrics, animation
    "dpcn.commands.validate",  # dpcn validate: check a solution file (LaCAM3 format)
    "dpcn.commands.plot",  # dpcn plot: Figs. D1-D4 from eval results
    "dpcn.commands.bench",  # dpcn bench env: throughput beside POGEMA
    "dpcn.commands.train",  # dpcn train intention: stage 1 (PPO + imitation)
    "dpcn.commands.export",  # dpcn export-weights: .safetensors for the native planner
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dpcn",
        description="DPCN multi-agent path finding: decentralized planning, centralized "
        "negotiation. Run `dpcn COMMAND --help` for a command's options.",
    )
    from dpcn import __version__

    parser.add_argument("--version", action="version", version=f"dpcn {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command. The one error handler of the CLI: a user-facing error (bad input
    reported by the core, an evaluation error, a file that cannot be read or written)
    becomes one line on stderr and exit code 2; anything else is a bug and keeps its
    traceback."""
    parser = build_parser()
    # `dpcn train STAGE` takes its flags from a dataclass (tyro): argparse leaves them
    # unparsed for it; every other command refuses what it does not know, as parse_args.
    args, rest = parser.parse_known_args(argv)
    if rest and not getattr(args, "takes_flags", False):
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    args.flags = rest
    from dpcn import DpcnError
    from dpcn.eval import EvalError
    from dpcn.nets import CheckpointError
    from dpcn.train.config import ArgsError

    try:
        return int(args.func(args) or 0)
    except (DpcnError, CheckpointError, EvalError, ArgsError, OSError) as e:
        print(f"dpcn {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

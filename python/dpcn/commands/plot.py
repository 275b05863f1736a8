"""`dpcn plot`: the paper's figures (D1-D4 style) from `dpcn eval --json` results."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "plot",
        help="draw Figs. D1-D4 style PNGs from eval results (needs matplotlib)",
        description=(
            "Draw SR and ET bars per obstacle density (Figs. D1/D2), SR against agents per "
            "benchmark map (Fig. D3) and SR/EL for the ablation (Fig. D4) from one or more "
            "`dpcn eval --json` files (one series each). Needs matplotlib: "
            "pip install 'dpcn[plot]'."
        ),
    )
    p.add_argument("results", nargs="+", metavar="RESULTS.json", help="eval result files")
    p.add_argument(
        "--out", default="plots", metavar="DIR", help="output directory (default: plots)"
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from dpcn.eval.plot import plot_results

    files = plot_results(args.results, args.out)
    for f in files:
        print(f"wrote {f}")
    return 0

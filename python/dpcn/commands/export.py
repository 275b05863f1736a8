"""``dpcn export-weights``: a checkpoint's network as ``.safetensors`` for the native
(Rust) planner (docs/training.md, "Native inference")."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "export-weights",
        help="write a checkpoint's network as .safetensors for the native planner",
        description="Write the intention network or PNSE of a checkpoint (.pt) as a "
        ".safetensors file with its architecture in the metadata, for the Rust planner "
        "(dpcn-rollout --policy checkpoint:FILE.safetensors, --engine native). Example: "
        "dpcn export-weights runs/intention/final.pt runs/intention/final.safetensors",
    )
    p.add_argument("checkpoint", help="an intention or PNSE checkpoint (.pt)")
    p.add_argument("out", help="the .safetensors file to write")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dpcn.nets.export import export_weights

    kind = export_weights(args.checkpoint, args.out)
    print(f"wrote {args.out} ({kind} network)")
    return 0

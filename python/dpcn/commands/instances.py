"""``dpcn instances export``: write instances as MovingAI ``.map`` + ``.scen`` files, so
other planners can solve the very same problems.

Instance k of a spec is a pure function of (spec, agents, seed, k): the same files on
every machine. (Evaluation suites will add ``--suite`` here.)
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

from dpcn import argtypes
from dpcn._core import Source
from dpcn.commands.flags import DefaultsFormatter


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "instances",
        help="write instances as MovingAI .map + .scen files, for other planners",
        description="Work with instance files. See `dpcn instances export --help`.",
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    e = sub.add_parser(
        "export",
        help="write K instances as .map + .scen pairs",
        description="Write K instances of a map spec as MovingAI .map + .scen pairs (and an "
        "index.json listing them). Example: dpcn instances export --map random:40x40:0.3 "
        "--agents 64 --count 10 --seed 0 --out runs/instances",
        formatter_class=DefaultsFormatter,
    )
    e.add_argument(
        "--map",
        default="random:40x40:0.3",
        help="random:HxW:DENSITY, random-independent:HxW:DENSITY, training, or FILE.map "
        "(random agents on that map)",
    )
    e.add_argument("--agents", type=argtypes.positive, default=8, help="agents per instance")
    e.add_argument("--count", type=argtypes.positive, default=10, help="number of instances K")
    e.add_argument("--seed", type=argtypes.seed, default=0, help="seed")
    e.add_argument("--out", required=True, help="output directory (created if missing)")
    from dpcn.eval.export import add_suite_arguments

    add_suite_arguments(e)  # --suite, --settings, --instances, --maps (docs/eval.md)
    e.set_defaults(func=export)


def _stem(spec: str) -> str:
    base = Path(spec).stem if spec.endswith(".map") else spec
    return re.sub(r"[^A-Za-z0-9.]+", "-", base).strip("-")


def export(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    if args.suite is not None:
        from dpcn.eval.export import export_command

        return export_command(args)
    if args.count < 1:
        raise SystemExit("dpcn instances export: --count must be at least 1")
    if args.map.endswith(".map"):
        src = Source.from_map(args.map, args.agents, args.count, args.seed)
    else:
        src = Source.parse(args.map, args.agents)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{_stem(args.map)}-a{args.agents}-s{args.seed}"
    table = Table(title=f"{args.count} instances of {args.map} -> {out}")
    for col in ("index", "map", "size", "density", "agents"):
        table.add_column(col, justify="right" if col != "map" else "left")
    rows = []
    for k in range(args.count):
        inst = src.instance(args.seed, k)
        map_path, scen_path = out / f"{stem}-{k:04d}.map", out / f"{stem}-{k:04d}.scen"
        inst.write(str(map_path), str(scen_path))
        rows.append(
            {
                "index": k,
                "map": map_path.name,
                "scen": scen_path.name,
                "height": inst.height,
                "width": inst.width,
                "density": inst.density,
                "agents": inst.agents,
            }
        )
        table.add_row(
            str(k),
            map_path.name,
            f"{inst.height}x{inst.width}",
            f"{inst.density:.3f}",
            str(inst.agents),
        )
    index = {"spec": args.map, "agents": args.agents, "seed": args.seed, "instances": rows}
    (out / "index.json").write_text(json.dumps(index, indent=1) + "\n")
    Console().print(table)
    return 0

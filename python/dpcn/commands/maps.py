"""``dpcn maps get`` / ``dpcn maps check``: the benchmark files the evaluation suites read,
fetched from their public sources with pinned SHA-256 hashes (``dpcn.maps``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from dpcn.commands.flags import DefaultsFormatter

NAMES = ("pogema", "movingai")
WHAT = {
    "pogema": "the POGEMA benchmark's instances (four map families, MAPF and lifelong) and "
    "published per-instance results, for the pogema-* suites",
    "movingai": "the MovingAI MAPF benchmark's room-32-32-4, ht_chantry and "
    "warehouse-10-20-10-2-2 maps with 25 random scenarios each, for the benchmark suite",
}


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "maps",
        help="download the POGEMA or MovingAI benchmark files the suites read (get, check)",
        description="Get the benchmark files. See `dpcn maps get --help`.",
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    benchmarks = "; ".join(f"{n}: {w}" for n, w in WHAT.items())
    g = sub.add_parser(
        "get",
        help="download a benchmark, check each file's pinned SHA-256, unpack it into DIR",
        description=(
            f"Download BENCHMARK from its public source into DIR ({benchmarks}). Every file's "
            "SHA-256 is pinned: a file that differs is not kept; files already in DIR with "
            "the pinned hash are not fetched again. The default DIR, "
            "$XDG_DATA_HOME/dpcn/pogema-benchmark or .../mapf-benchmark (XDG_DATA_HOME "
            "unset: ~/.local/share), is where `dpcn eval` looks when neither --maps nor "
            "$DPCN_POGEMA / $DPCN_MAPS is given; for another DIR, pass it to `dpcn eval --maps`."
        ),
        formatter_class=DefaultsFormatter,
    )
    g.add_argument("benchmark", choices=NAMES, metavar="BENCHMARK", help="pogema or movingai")
    g.add_argument(
        "dir",
        nargs="?",
        default=None,
        metavar="DIR",
        help="where to write the files (created if missing; default: the data folder above)",
    )
    g.add_argument(
        "--mirror",
        metavar="URL",
        default=None,
        help="fetch every file from URL followed by the original address's path (a copy "
        "of the sources on another server)",
    )
    g.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
    g.set_defaults(func=get)
    c = sub.add_parser(
        "check",
        help="check that DIR holds every file of a benchmark with its pinned SHA-256",
        description="Compare the files in DIR with the pinned SHA-256 of BENCHMARK's files. "
        "Exit 0: all present and equal; 1: some missing or different (listed).",
        formatter_class=DefaultsFormatter,
    )
    c.add_argument("benchmark", choices=NAMES, metavar="BENCHMARK", help="pogema or movingai")
    c.add_argument(
        "dir", nargs="?", default=None, metavar="DIR", help="default: as for `dpcn maps get`"
    )
    c.set_defaults(func=check)


def _dir(args: argparse.Namespace) -> Path:
    from dpcn.maps import default_dir

    return Path(args.dir) if args.dir is not None else default_dir(args.benchmark)


def get(args: argparse.Namespace) -> int:
    from rich.console import Console

    from dpcn import maps

    root = _dir(args)
    fetched, kept = maps.get(args.benchmark, root, mirror=args.mirror, quiet=args.quiet)
    if not args.quiet:
        bench = maps.benchmarks()[args.benchmark]
        Console(stderr=True).print(
            f"{args.benchmark}: {fetched} files fetched, {kept} already there, all "
            f"{len(bench.files)} match their pinned SHA-256 in {root}",
            markup=False,
            highlight=False,
            soft_wrap=True,
        )
    return 0


def check(args: argparse.Namespace) -> int:
    from dpcn import maps

    root = _dir(args)
    bad = maps.check(args.benchmark, root)
    total = len(maps.benchmarks()[args.benchmark].files)
    if bad:
        print(f"{root}: {len(bad)} of {total} {args.benchmark} files missing or different:")
        for path in bad:
            print(f"  {path}")
        return 1
    print(f"{root}: all {total} {args.benchmark} files match their pinned SHA-256")
    return 0

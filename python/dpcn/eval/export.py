"""Export a suite's instances as MovingAI `.map` + `.scen` files, so that other planners
(LaCAM, EECBS, ...) solve the very same instances (docs/design.md, conventions).

Layout: `OUT/<suite>/<setting>/<setting>-<index>.map` and `.scen` (index from 0, as in
the eval JSON's `per_instance[].index`), plus `OUT/<suite>/manifest.json` with the
settings, step limits, core seeds and file names.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from dpcn.eval.suites import build_instances, core_seed, get_suite, select_settings


def export_suite(
    suite: str,
    out: str | Path,
    *,
    settings: list[str] | None = None,
    instances: int | None = None,
    seed: int = 0,
    maps: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Write the files; returns the manifest."""
    s = get_suite(suite)
    root = Path(out) / suite
    manifest: dict[str, Any] = {"suite": suite, "seed": seed, "settings": []}
    for setting in select_settings(s, settings, instances):
        d = root / setting.name
        d.mkdir(parents=True, exist_ok=True)
        files = []
        for i, inst in enumerate(build_instances(suite, setting, seed, maps)):
            stem = f"{setting.name}-{i}"
            map_path, scen_path = d / f"{stem}.map", d / f"{stem}.scen"
            inst.write(str(map_path), str(scen_path))
            files.append(
                {
                    "index": i,
                    "map": str(map_path.relative_to(root)),
                    "scen": str(scen_path.relative_to(root)),
                }
            )
        manifest["settings"].append(
            {
                **setting.describe(),
                "core_seed": core_seed(suite, setting.name, seed),
                "files": files,
            }
        )
    root.mkdir(parents=True, exist_ok=True)
    with open(root / "manifest.json", "w") as f:
        json.dump(manifest, f, indent=1)
        f.write("\n")
    return manifest


def add_suite_arguments(p: Any) -> None:
    """The suite options of `dpcn instances export` (which otherwise exports a map spec)."""
    from dpcn.eval.suites import SUITES

    p.add_argument(
        "--suite",
        choices=list(SUITES),
        help="export an evaluation suite's instances instead of --map/--count: "
        "OUT/<suite>/<setting>/<setting>-<i>.map/.scen and a manifest.json",
    )
    p.add_argument(
        "--settings",
        metavar="A,B,...",
        help="with --suite: comma list of setting names (default: all)",
    )
    p.add_argument(
        "--instances",
        type=int,
        metavar="N",
        help="with --suite: the first N instances of each setting",
    )
    p.add_argument(
        "--maps", metavar="DIR", help="with --suite benchmark: MovingAI MAPF benchmark directory"
    )


def export_command(args: Any) -> int:
    from rich.console import Console
    from rich.table import Table

    from dpcn.eval.suites import parse_settings

    console = Console()
    manifest = export_suite(
        args.suite,
        args.out,
        settings=parse_settings(args.settings),
        instances=args.instances,
        seed=args.seed,
        maps=args.maps,
    )
    t = Table(title=f"suite {args.suite} (seed {args.seed}) -> {Path(args.out) / args.suite}")
    for col in ("setting", "agents", "size", "T", "instances"):
        t.add_column(col, justify="left" if col == "setting" else "right")
    for s in manifest["settings"]:
        t.add_row(
            s["setting"],
            str(s["agents"]),
            f"{s['height']}x{s['width']}",
            str(s["max_steps"]),
            str(len(s["files"])),
        )
    console.print(t)
    return 0

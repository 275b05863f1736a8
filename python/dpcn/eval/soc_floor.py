"""Sum of costs against published lacam3 on the POGEMA benchmark, with the floor no plan
can go below: per cell, on the instances both solve, the mean of dpcn's SoC / lacam3's
and the mean of the instance's sum-of-costs lower bound (every agent's distance to its
goal, POGEMA's count) / lacam3's SoC. Where lacam3 is within a few percent of the lower
bound (few agents), no planner can reach a ratio much below 1 (docs/results.md).

    python -m dpcn.eval.soc_floor results/pogema/*_policy-lacam-refine1s.json [--maps DIR]
        [--target 0.97] [--json OUT]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dpcn.eval.matched import matched_cells


def soc_floor(results: list[dict[str, Any]], root: Path, target: float) -> list[dict[str, Any]]:
    """One row per (planner, POGEMA cell): `both_solved`, `soc_ratio` (mean of dpcn SoC /
    lacam3 SoC), `floor` (mean of the SoC lower bound / lacam3 SoC: the least mean ratio
    any plan reaches) and `target_reachable` (`floor <= target`)."""
    rows = []
    for name, s, pairs in matched_cells(results, root, "LaCAM"):
        both = [(r, m) for r, m in pairs if r["solved"] and m["CSR"] >= 1.0 and m["SoC"]]
        if not both:
            continue
        floor = float(np.mean([r["soc_lb"] / m["SoC"] for r, m in both]))
        rows.append(
            {
                "planner": name,
                "setting": s["setting"],
                "both_solved": len(both),
                "soc_ratio": float(np.mean([r["soc"] / m["SoC"] for r, m in both])),
                "floor": floor,
                "target": target,
                "target_reachable": floor <= target,
            }
        )
    return rows


def soc_floor_markdown(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    target = rows[0]["target"]
    out = [
        "| planner | cell | both solve | SoC / lacam3 | lower bound / lacam3 "
        f"| {target} reachable |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['planner']} | {r['setting']} | {r['both_solved']} | {r['soc_ratio']:.3f} "
            f"| {r['floor']:.3f} | {'yes' if r['target_reachable'] else 'no'} |"
        )
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    import argparse
    import json
    import sys

    from dpcn.eval import EvalError
    from dpcn.eval.pogema import resolve_dir
    from dpcn.eval.results import load_json

    ap = argparse.ArgumentParser(
        prog="python -m dpcn.eval.soc_floor",
        description="Per POGEMA MAPF cell: dpcn's SoC over published lacam3's and the sum of "
        "costs lower bound over lacam3's (the least ratio any plan reaches), on the instances "
        "both solve.",
    )
    ap.add_argument("results", nargs="+", help="result JSON files of `dpcn eval --suite pogema-*`")
    ap.add_argument("--maps", default=None, help="the POGEMA benchmark directory")
    ap.add_argument("--target", type=float, default=0.97, help="the ratio asked for (default 0.97)")
    ap.add_argument("--json", default=None, metavar="OUT", help="also write the rows as JSON")
    args = ap.parse_args()
    try:
        loaded = [load_json(p) for p in args.results]
        rows = soc_floor(loaded, resolve_dir(args.maps), args.target)
        print(soc_floor_markdown(rows))
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    except OSError as e:
        sys.exit(f"python -m dpcn.eval.soc_floor: error: {e.filename}: {e.strerror}")
    except EvalError as e:
        sys.exit(f"python -m dpcn.eval.soc_floor: error: {e}")

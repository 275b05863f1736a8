"""Time per instance against a published method on the POGEMA benchmark: dpcn's ET over
the method's published runtime on the same instance (matched by map, seed and agents),
as a distribution per planner (median, 90th percentile, max), since a mean per cell hides
the slow instances (docs/pogema.md).

    python -m dpcn.eval.time_ratios results/pogema/*.json [--maps DIR]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dpcn.eval.matched import matched_cells
from dpcn.eval.published import LABELS


def time_ratios(
    results: list[dict[str, Any]], root: Path, method: str = "MAPF-GPT-DDG-2M"
) -> list[dict[str, Any]]:
    """Per planner (over its result files): the distribution over every instance of every
    POGEMA MAPF cell of dpcn's ET / `method`'s published runtime on the same instance
    (matched by map, seed and agents): median, 90th percentile, max, the share above a
    tenth, and how many instances were matched. A mean per cell hides the slow instances;
    this is the claim as it holds per instance."""
    per_planner: dict[str, list[float]] = {}
    worst_cell: dict[str, float] = {}
    for name, _, pairs in matched_cells(results, root, method):
        cell = [r["et"] / m["runtime"] for r, m in pairs if m.get("runtime")]
        if cell:
            share = float(np.mean(np.asarray(cell) > 0.1))
            worst_cell[name] = max(worst_cell.get(name, 0.0), share)
        per_planner.setdefault(name, []).extend(cell)
    out = []
    for planner, ratios in per_planner.items():
        if not ratios:
            continue
        a = np.asarray(ratios)
        out.append(
            {
                "planner": planner,
                "method": method,
                "instances": len(a),
                "median": float(np.median(a)),
                "p90": float(np.quantile(a, 0.9)),
                "max": float(a.max()),
                "above_tenth": float((a > 0.1).mean()),
                "above_tenth_worst_cell": worst_cell[planner],
            }
        )
    return out


def time_ratio_markdown(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    method = LABELS.get(rows[0]["method"], rows[0]["method"])
    out = [
        f"| ET / {method}'s runtime, per instance | instances | median | 90th pct | max "
        "| share above 0.1 | in its worst cell |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['planner']} | {r['instances']} | {r['median']:.3f} | {r['p90']:.3f} "
            f"| {r['max']:.2f} | {r['above_tenth']:.2f} | {r['above_tenth_worst_cell']:.2f} |"
        )
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    import argparse
    import sys

    from dpcn.eval import EvalError
    from dpcn.eval.pogema import resolve_dir
    from dpcn.eval.results import load_json

    ap = argparse.ArgumentParser(
        prog="python -m dpcn.eval.time_ratios",
        description="Per planner, the per-instance ET / MAPF-GPT-DDG-2M's published runtime "
        "(median, 90th percentile, max, share above 0.1) over every POGEMA MAPF cell.",
    )
    ap.add_argument("results", nargs="+", help="result JSON files of `dpcn eval --suite pogema-*`")
    ap.add_argument("--maps", default=None, help="the POGEMA benchmark directory")
    args = ap.parse_args()
    try:
        loaded = [load_json(p) for p in args.results]
        print(time_ratio_markdown(time_ratios(loaded, resolve_dir(args.maps))))
    except OSError as e:
        sys.exit(f"python -m dpcn.eval.time_ratios: error: {e.filename}: {e.strerror}")
    except EvalError as e:
        sys.exit(f"python -m dpcn.eval.time_ratios: error: {e}")

"""The shield table of docs/results.md from `dpcn eval --json` results of several planners
on the same instances: SR, EL/LB, TM, ET per setting, and EL/LB and TM paired
over the instances that a planner and the reference (LaCAM alone) both solved.

    python bench/shield_table.py --ref lacam none=dpcn.json pibt=pibt.json lacam=lacam.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def load(path: str) -> dict[str, list[dict]]:
    d = json.load(open(path))
    return {s["setting"]: s["per_instance"] for s in d["settings"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="NAME=FILE.json")
    p.add_argument("--ref", default=None, help="NAME of the reference for the paired columns")
    args = p.parse_args()
    runs = {k: load(v) for k, v in (r.split("=", 1) for r in args.runs)}
    ref = runs.get(args.ref) if args.ref else None
    settings = list(next(iter(runs.values())))
    print(
        "| setting | planner | SR | EL/LB | TM | ET s | paired with "
        f"{args.ref}: n, EL/LB, {args.ref} EL/LB, TM, {args.ref} TM |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for s in settings:
        for name, run in runs.items():
            rows = run[s]
            ok = [r for r in rows if r["solved"]]
            sr = len(ok) / len(rows)
            el_lb = np.mean([r["steps"] / max(r["el_lb"], 1) for r in ok]) if ok else float("nan")
            tm = np.mean([r["moves"] for r in ok]) if ok else float("nan")
            et = np.mean([r["et"] for r in rows])
            paired = ""
            if ref is not None and name != args.ref:
                both = [
                    (a, b) for a, b in zip(rows, ref[s], strict=True) if a["solved"] and b["solved"]
                ]
                if both:
                    ratio = lambda r: r["steps"] / max(r["el_lb"], 1)  # noqa: E731
                    paired = (
                        f"{len(both)}, {np.mean([ratio(a) for a, _ in both]):.3f}, "
                        f"{np.mean([ratio(b) for _, b in both]):.3f}, "
                        f"{np.mean([a['moves'] for a, _ in both]):.0f}, "
                        f"{np.mean([b['moves'] for _, b in both]):.0f}"
                    )
            print(f"| {s} | {name} | {sr:.3f} | {el_lb:.3f} | {tm:.0f} | {et:.3f} | {paired} |")


if __name__ == "__main__":
    main()

"""Per-instance ET of the full native planner on the paper-random settings, one instance
at a time (`--envs 1`, one core thread), in CPU seconds of this process as well as wall
seconds, beside LaCAM3's first-solution CPU times quoted in docs/results.md (the native
engine's target).

`dpcn eval` times each timestep with the wall clock; on a shared, oversubscribed machine
that counts the time other jobs held the core. This script runs the same instances
through the same `run_setting` twice per setting, once timing steps with the wall clock
and once with `time.process_time` (CPU time of all threads of this process; with one
core thread that is the planner's own time). `--policy lacam` reports the core LaCAM's
first-solution times from the same run instead.

    python bench/native_et.py --instances 30 --json et.json

With `--lacam3 BIN --manifest M` (a lacam3 binary you built, and the manifest of
`dpcn instances export --suite paper-random --instances N`: the same instances), LaCAM3
also runs on each setting's instances right after ours, in the same run, and its
first-solution time (its own wall clock, distance tables included) stands beside our
wall ET; see bench/lacam3_side_by_side.py for how it is called.

    dpcn instances export --suite paper-random --instances 10 --out inst
    python bench/native_et.py --instances 10 --lacam3 LACAM3_BIN \
        --manifest inst/paper-random/manifest.json --json et.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import types
from pathlib import Path

from rich.console import Console
from rich.table import Table

from dpcn.eval import runner
from dpcn.eval.planner import RunOptions
from dpcn.eval.runner import run_setting
from dpcn.eval.suites import get_suite, select_settings

#: LaCAM3's first-solution CPU time on this machine, by agent count (s).
LACAM3 = {32: "0.02-0.09", 64: "0.02-0.09", 128: "0.02-0.09", 256: "0.4"}


def run(setting, opt: RunOptions, clock) -> dict:
    runner.time = types.SimpleNamespace(perf_counter=clock)
    try:
        return run_setting(setting, opt)
    finally:
        runner.time = time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--instances", type=int, default=30)
    ap.add_argument("--settings", default=None, help="comma list (default: all 12)")
    ap.add_argument("--policy", default="learned", help="learned (native DPCN) or lacam")
    ap.add_argument("--lacam-seconds", type=float, default=1.0)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--lacam3", default=None, help="a lacam3 binary to run on the same instances")
    ap.add_argument("--manifest", default=None, help="with --lacam3: manifest.json of the export")
    args = ap.parse_args()
    if bool(args.lacam3) != bool(args.manifest):
        ap.error("--lacam3 and --manifest go together")
    exported = {}
    if args.manifest:
        sys.path.insert(0, str(Path(__file__).parent))
        from lacam3_side_by_side import lacam3

        root = Path(args.manifest).parent
        for m in json.loads(Path(args.manifest).read_text())["settings"]:
            exported[m["setting"]] = [(root / f["map"], root / f["scen"]) for f in m["files"]]
    lacam = args.policy == "lacam"
    opt = RunOptions(
        suite="paper-random",
        policy=args.policy,
        winner="max-id" if lacam else "pnse",
        engine="auto" if lacam else "native",
        envs=1,
        threads=1,
        lacam_seconds=args.lacam_seconds,
    )
    names = args.settings.split(",") if args.settings else None
    rows = []
    for s in select_settings(get_suite("paper-random"), names, args.instances):
        rec_cpu = run(s, opt, time.process_time)
        rec_wall = run(s, opt, time.perf_counter)
        cpu = [p["et"] for p in rec_cpu["per_instance"]]
        wall = [p["et"] for p in rec_wall["per_instance"]]
        solved = [p["et"] for p in rec_cpu["per_instance"] if p["solved"]]
        row = {
            "setting": s.name,
            "agents": s.agents,
            "instances": len(cpu),
            "sr": rec_cpu["sr"],
            "cpu_et_median_solved": statistics.median(solved) if solved else None,
            "cpu_et_mean": statistics.mean(cpu),
            "wall_et_median": statistics.median(wall),
            "lacam3": LACAM3[s.agents],
        }
        if lacam:
            row["first_solution_s_median"] = rec_cpu.get("first_solution_s_median")
        if args.lacam3:
            files = exported.get(s.name, [])[: len(wall)]
            if len(files) < len(wall):
                need = f"{s.name} has {len(files)} instances, {len(wall)} needed"
                sys.exit(f"{args.manifest}: {need}")
            runs = [lacam3(args.lacam3, m, sc, s.agents, 10.0) for m, sc in files]
            t = [r["first_s"] for r in runs if r["solved"]]
            row["lacam3_measured_median"] = statistics.median(t) if t else None
            row["lacam3_sr"] = sum(r["solved"] for r in runs) / len(runs)
        rows.append(row)
        Console().print(row)
    table = Table(title=f"paper-random, {args.policy}, one instance at a time (seconds)")
    cols = ["setting", "n", "SR", "CPU ET median (solved)", "CPU ET mean", "wall ET median"]
    cols += ["LaCAM first solution median"] if lacam else []
    cols += ["LaCAM3 measured median", "wall ET / LaCAM3"] if args.lacam3 else []
    for c in cols + ["LaCAM3"]:
        table.add_column(c)
    for r in rows:
        f = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
        cells = [r["setting"], str(r["instances"]), f"{r['sr']:.2f}"]
        cells += [f(r["cpu_et_median_solved"]), f(r["cpu_et_mean"]), f(r["wall_et_median"])]
        cells += [f"{r['first_solution_s_median']:.4f}"] if lacam else []
        if args.lacam3:
            t = r["lacam3_measured_median"]
            cells += [f(t), f"{r['wall_et_median'] / t:.2f}x" if t else "-"]
        table.add_row(*cells, r["lacam3"])
    Console().print(table)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"meta": vars(args), "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()

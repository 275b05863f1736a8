"""The core's LaCAM beside LaCAM3 (Okumura's lacam3, built by you from its public source)
on the same exported instances: time to a first solution, solved, makespan / lower bound.

Export the instances first, then point this at the manifest and at a lacam3 binary:

    dpcn instances export --suite paper-random --instances 10 --out /tmp/inst
    python bench/lacam3_side_by_side.py --manifest /tmp/inst/paper-random/manifest.json \\
        --lacam3 /tmp/lacam3/lacam3_bin --reps 3 --json side.json

LaCAM3 runs as `lacam3 -m MAP -i SCEN -N n -t S --no-star -v 0 -o FILE` (first solution,
its other defaults: swap, scatter, 10 PIBT runs per node); its time is its own
`comp_time_initial_solution` (wall ms from before its distance tables to the first
solution; the file parse and process start are outside it). Ours is the core LaCAM's
search from the starts (`take_teacher_log` seconds) and, beside it, that plus the reset
that builds the BFS distance fields (`reset_seconds`), one thread. The two sides
alternate instance by instance inside one run, each `--reps` times; a row's time is the
median over instances of the per-instance median over reps. Times are wall seconds: on a
shared machine only ratios from the same run mean anything.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from dpcn._core import Instance, Source, World


def ours(map_path: Path, scen_path: Path, agents: int, seconds: float) -> dict:
    inst = Instance.from_files(map_path, scen_path, agents)
    world = World([Source.instances([inst])], threads=1)
    world.set_teacher_budget(0, seconds)
    world.reset(0, episodes=1)
    probs = np.zeros((world.num_agents, 5), dtype=np.float32)
    world.teacher_probs("lacam", probs)
    log = world.take_teacher_log()
    search = float(log["seconds"][0])
    lb = int(log["lb"][0])
    return {
        "solved": bool(log["solved"][0]),
        "search_s": search,
        "with_dist_s": search + world.reset_seconds(),
        "el_over_lb": int(log["makespan"][0]) / max(lb, 1) if log["solved"][0] else None,
        "nodes": int(log["nodes"][0]),
    }


def lacam3(binary: str, map_path: Path, scen_path: Path, agents: int, seconds: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.txt"
        cmd = [binary, "-m", str(map_path), "-i", str(scen_path), "-N", str(agents)]
        cmd += ["-t", str(max(1, round(seconds))), "--no-star", "-v", "0", "-o", str(out)]
        subprocess.run(cmd, check=False, capture_output=True, timeout=seconds + 60)
        fields = {}
        if out.exists():
            for line in out.read_text().splitlines():
                key, sep, value = line.partition("=")
                if sep and key != "solution":
                    fields[key] = value
    solved = fields.get("solved") == "1"
    lb = int(fields.get("makespan_lb", "0") or 0)
    return {
        "solved": solved,
        "first_s": int(fields.get("comp_time_initial_solution", "-1")) / 1000.0,
        "el_over_lb": int(fields["makespan"]) / max(lb, 1) if solved else None,
    }


def median(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def mean_el(runs: list[dict]) -> float:
    """Mean EL/LB over the solved runs (0 when none solved)."""
    return statistics.mean([r["el_over_lb"] for r in runs if r["solved"]] or [0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--manifest", required=True, help="manifest.json of `dpcn instances export --suite`"
    )
    ap.add_argument("--lacam3", required=True, help="lacam3 binary")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0, help="time limit per search, both sides")
    ap.add_argument("--settings", default=None, help="comma list (default: all in the manifest)")
    ap.add_argument("--json", default=None, help="write the per-instance rows here")
    args = ap.parse_args()
    manifest = json.loads(Path(args.manifest).read_text())
    root = Path(args.manifest).parent
    wanted = set(args.settings.split(",")) if args.settings else None
    rows = []
    print(
        "| setting | n | SR ours / LaCAM3 | EL/LB ours / LaCAM3 | first solution s: ours search, "
        "ours + distance fields, LaCAM3 (medians) | LaCAM3 / ours+dist |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for s in manifest["settings"]:
        if wanted and s["setting"] not in wanted:
            continue
        per = []
        for f in s["files"]:
            m, sc = root / f["map"], root / f["scen"]
            a_runs, b_runs = [], []
            for _ in range(args.reps):
                a_runs.append(ours(m, sc, s["agents"], args.seconds))
                b_runs.append(lacam3(args.lacam3, m, sc, s["agents"], args.seconds))
            row = {
                "setting": s["setting"],
                "index": f["index"],
                "ours": a_runs[0]
                | {
                    "search_s": median([r["search_s"] for r in a_runs]),
                    "with_dist_s": median([r["with_dist_s"] for r in a_runs]),
                },
                "lacam3": b_runs[0] | {"first_s": median([r["first_s"] for r in b_runs])},
            }
            per.append(row)
        rows += per
        n = len(per)
        sr_a = sum(r["ours"]["solved"] for r in per) / n
        sr_b = sum(r["lacam3"]["solved"] for r in per) / n
        el_a = mean_el([r["ours"] for r in per])
        el_b = mean_el([r["lacam3"] for r in per])
        t_a = median([r["ours"]["search_s"] for r in per])
        t_d = median([r["ours"]["with_dist_s"] for r in per])
        t_b = median([r["lacam3"]["first_s"] for r in per if r["lacam3"]["solved"]])
        ratio = f"{t_b / t_d:.1f}x" if t_b and t_d else "-"
        print(
            f"| {s['setting']} | {n} | {sr_a:.2f} / {sr_b:.2f} | {el_a:.3f} / {el_b:.3f} | "
            f"{t_a:.4f}, {t_d:.4f}, {t_b if t_b is None else format(t_b, '.3f')} | {ratio} |",
            flush=True,
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"cpus": os.cpu_count(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()

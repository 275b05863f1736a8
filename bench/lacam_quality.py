"""The core's LaCAM, old against new, on the same instances in one run: solution quality
(SOC / SOC lower bound, makespan / makespan lower bound), SR and CPU time.

    nice python bench/lacam_quality.py --instances 10 --json results/lacam_quality.json

Configurations (`lacam::Options`; swap on everywhere, first solution, no refinement):
`classic` is LaCAM before the space-utilization scatter and the best-of-k PIBT runs
(scatter off, one PIBT run per successor), `default` the defaults of `--policy lacam`;
`--configs` adds others as NAME:SCATTER:K[:IR] (e.g. `k1:1:1,k3:1:3`; `star:1:3:0` is
LaCAM* without iterative refinement), `--lacam3 BIN` lacam3's
first solution at one thread (see `lacam3` below). With `--refine` both sides are
anytime: the core's `default` (and `--configs`) with LaCAM* refinement of the sum of
costs (`--lacam-refine`) for the whole `--seconds`, lacam3 without `--no-star` for its
time limit `--seconds`; the rows then also give the first solution's SOC/LB and time.
Instance sets: the
paper-random settings at 30% obstacles and 128 agents at 15% (the eval suite's
instances, seed 0), and MovingAI room-32-32-4 at 100/130 agents, ht_chantry at 400/460
and warehouse-10-20-10-2-2 at 500/510 (the first `--instances` random scenarios of
`--maps`). Each instance is one `--policy lacam` episode in the core (one budget for the
episode, `--seconds` and 1e6 nodes; no step limit unless `--max-steps`): SR is the share
that reached the goals, the ratios are means over the solved ones, SOC is LaCAM3's (each
agent's first timestep from which it stays on its goal), CPU is the process time of the
episode (the reset that builds the distance fields, its LaCAM searches, the env's steps
and this loop's reads), one thread. The configurations alternate instance by instance.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from dpcn._core import Source, World
from dpcn.eval.suites import (
    BENCHMARK_SCENS,
    benchmark_setting,
    build_instances,
    get_suite,
    instance_files,
)

PAPER = ("32a_30x30_d30", "64a_40x40_d30", "128a_40x40_d30", "256a_100x100_d30", "128a_40x40_d15")
MOVINGAI = (
    ("room-32-32-4", 32, 32, (100, 130)),
    ("ht_chantry", 141, 162, (400, 460)),
    ("warehouse-10-20-10-2-2", 84, 170, (500, 510)),
)
NO_STEP_LIMIT = 2**32 - 1


def episode(
    inst: Any, options: dict[str, Any], seconds: float, max_steps: int, refine: bool
) -> dict:
    """One `--policy lacam` episode on `inst`; SOC from the positions after every step."""
    world = World([Source.instances([inst])], max_steps=max_steps, threads=1)
    world.set_teacher_budget(1_000_000, seconds, per_episode=True)
    world.set_teacher_options(swap=True, refine=refine, **options)
    c0 = time.process_time()  # the distance fields (the reset) count, as in lacam3's time
    world.reset(0, episodes=1)
    n = world.num_agents
    pos = np.zeros((n, 2), np.int32)
    goals = np.zeros((n, 2), np.int32)
    world.goals(goals)
    world.positions(pos)
    last_off = np.where(np.any(pos != goals, axis=1), 0, -1)
    dones = np.zeros(1, np.uint8)
    t = 0
    while not dones[0]:
        world.step_builtin("lacam", "max-id", False, 1, dones)
        t += 1
        world.positions(pos)
        last_off[np.any(pos != goals, axis=1)] = t
    cpu = time.process_time() - c0
    ep = world.take_episodes()
    log = world.take_teacher_log()
    d = np.asarray(inst.distances())
    solved = bool(ep["solved"][0])
    return {
        "solved": solved,
        "soc": int((last_off + 1).sum()) if solved else None,
        "makespan": int(ep["steps"][0]) if solved else None,
        "soc_lb": int(d.sum()),
        "el_lb": int(d.max(initial=0)),
        "cpu_s": cpu,
        "search_s": float(np.sum(log["seconds"])),
        "plans": len(log["t"]),
        "end": str(log["status"][-1]) if len(log["t"]) else "solved",
        # The search from the starts: its first plan's SOC and time, the returned plan's.
        "first_soc": int(log["first_solution_soc"][0]) if solved else None,
        "first_s": float(log["first_solution_s"][0]) if solved else None,
        "final_s": float(log["final_solution_s"][0]) if solved else None,
    }


def lacam3(
    binary: str, inst: Any, files: tuple[Path, Path] | None, seconds: float, anytime: bool
) -> dict:
    """lacam3's first solution (`--no-star`; `anytime`: its LaCAM* search for the whole
    time limit instead), one thread (`--no-multi-thread`, which also leaves out its
    refiner threads), its other defaults: swap, scatter, 10 PIBT runs) on the same
    instance; CPU is the child's user + system time (its file parsing, distance tables
    and output included)."""
    with tempfile.TemporaryDirectory() as tmp:
        if files is None:
            files = (Path(tmp) / "i.map", Path(tmp) / "i.scen")
            inst.write(str(files[0]), str(files[1]))
        out = Path(tmp) / "result.txt"
        cmd = [binary, "-m", str(files[0]), "-i", str(files[1]), "-N", str(inst.agents)]
        cmd += ["-t", str(max(1, round(seconds))), "--no-multi-thread"]
        cmd += [] if anytime else ["--no-star"]
        cmd += ["-v", "0", "-o", str(out)]
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, _, usage = os.wait4(p.pid, 0)
        fields = {}
        if out.exists():
            for line in out.read_text().splitlines():
                key, sep, value = line.partition("=")
                if sep and key != "solution":
                    fields[key] = value
    solved = fields.get("solved") == "1"
    return {
        "solved": solved,
        "soc": int(fields["soc"]) if solved else None,
        "makespan": int(fields["makespan"]) if solved else None,
        "soc_lb": int(fields.get("soc_lb", 0) or 0),
        "el_lb": int(fields.get("makespan_lb", 0) or 0),
        "cpu_s": usage.ru_utime + usage.ru_stime,
        # Its log gives the first solution's time (ms) but its cost as the sum of loss.
        "first_s": float(fields["comp_time_initial_solution"]) / 1e3 if solved else None,
    }


def summary(runs: list[dict]) -> dict[str, Any]:
    ok = [r for r in runs if r["solved"]]
    mean = lambda xs: statistics.mean(xs) if xs else None  # noqa: E731
    cpu = [r["cpu_s"] for r in runs]
    firsts = [r["first_s"] for r in ok if r.get("first_s") is not None]
    return {
        "n": len(runs),
        "sr": len(ok) / max(len(runs), 1),
        "soc_over_lb": mean([r["soc"] / r["soc_lb"] for r in ok if r["soc_lb"]]),
        "el_over_lb": mean([r["makespan"] / r["el_lb"] for r in ok if r["el_lb"]]),
        "first_soc_over_lb": mean(
            [r["first_soc"] / r["soc_lb"] for r in ok if r["soc_lb"] and r.get("first_soc")]
        ),
        "first_s_median": statistics.median(firsts) if firsts else None,
        "cpu_s_median": statistics.median(cpu) if cpu else None,
        "cpu_s_max": max(cpu) if cpu else None,
    }


def fmt(x: float | None, f: str) -> str:
    return "-" if x is None else format(x, f)


def row(name: str, config: str, s: dict[str, Any], refine: bool) -> str:
    first = (
        f" {fmt(s['first_soc_over_lb'], '.3f')} | {fmt(s['first_s_median'], '.3f')} |"
        if refine
        else ""
    )
    return (
        f"| {name} | {config} | {s['n']} | {s['sr']:.2f} | {fmt(s['soc_over_lb'], '.3f')} | "
        f"{fmt(s['el_over_lb'], '.3f')} | {fmt(s['cpu_s_median'], '.3f')} / "
        f"{fmt(s['cpu_s_max'], '.3f')} |{first}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--instances", type=int, default=10, help="per setting (default 10)")
    ap.add_argument("--seconds", type=float, default=10.0, help="LaCAM budget per episode")
    ap.add_argument("--max-steps", type=int, default=None, help="step limit (default: none)")
    ap.add_argument("--maps", default="../shared/mapf-benchmark", help="MovingAI benchmark dir")
    ap.add_argument(
        "--configs",
        default="",
        help="more NAME:SCATTER:K[:IR] configurations (IR 0: LaCAM* without iterative "
        "refinement under --refine)",
    )
    ap.add_argument("--sets", default="paper,movingai", help="paper, movingai or both")
    ap.add_argument("--json", default=None, help="write every run here")
    ap.add_argument("--lacam3", default=None, help="a lacam3 binary: its first solution too")
    ap.add_argument(
        "--refine", action="store_true", help="anytime: LaCAM* refinement on both sides"
    )
    args = ap.parse_args()
    configs: dict[str, dict[str, Any]] = {"default": {}}
    if not args.refine:
        configs = {"classic": {"scatter": False, "pibt_runs": 1}, **configs}
    for spec in filter(None, args.configs.split(",")):
        name, scatter, k, *ir = spec.split(":")
        configs[name] = {"scatter": scatter == "1", "pibt_runs": int(k)}
        if ir:
            configs[name]["iterative_refinement"] = ir[0] == "1"
    limit = args.max_steps or NO_STEP_LIMIT
    suite = get_suite("paper-random")
    sets: list[tuple[str, list[tuple[str, list[Any], Any]]]] = []
    if "paper" in args.sets:
        settings = [suite.setting(s) for s in PAPER]
        sets.append(
            (
                "paper-random",
                [
                    (s.name, build_instances("paper-random", s, 0)[: args.instances], None)
                    for s in settings
                ],
            )
        )
    if "movingai" in args.sets:
        group = []
        for m, h, w, ladder in MOVINGAI:
            for a in ladder:
                s = benchmark_setting(m, h, w, 1024, a)
                s = replace(s, instances=min(args.instances, BENCHMARK_SCENS))
                files = instance_files(s, args.maps)
                group.append((s.name, build_instances("benchmark", s, 0, args.maps), files))
        sets.append(("MovingAI maps", group))
    head = "| setting | LaCAM | n | SR | SOC/LB | makespan/LB | CPU s (median / max) |"
    rule = "| --- | --- | --- | --- | --- | --- | --- |"
    if args.refine:
        head += " first SOC/LB | first solution s (median) |"
        rule += " --- | --- |"
    print(head)
    print(rule)
    out: dict[str, Any] = {
        "configs": configs,
        "seconds": args.seconds,
        "refine": args.refine,
        "rows": [],
    }
    names = list(configs) + (["lacam3"] if args.lacam3 else [])
    for set_name, group in sets:
        pooled: dict[str, list[dict]] = {c: [] for c in names}
        for name, insts, files in group:
            runs: dict[str, list[dict]] = {c: [] for c in names}
            for k, inst in enumerate(insts):
                for c in names:
                    if c == "lacam3":
                        f = files[k] if files else None
                        r = lacam3(args.lacam3, inst, f, args.seconds, args.refine)
                    else:
                        r = episode(inst, configs[c], args.seconds, limit, args.refine)
                    runs[c].append(r)
                    key = {"set": set_name, "setting": name, "index": k, "config": c}
                    out["rows"].append(key | r)
            for c in names:
                pooled[c] += runs[c]
                print(row(name, c, summary(runs[c]), args.refine), flush=True)
        for c in names:
            print(row(f"**{set_name}**", c, summary(pooled[c]), args.refine), flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()

"""Every core in one solve: 2 threads against 1 on one instance.

1. The native planner (`dpcn`: shipped intention network + PNSE) at 10,000 agents on a
   generated map: wall time per timestep (median over the timesteps of each run, then
   over runs), 1 and 2 threads alternating. The intention network's rows go across the
   threads in blocks (`nets/intention.rs`); the rest of the timestep stays on one.
2. LaCAM* refinement (`--lacam-refine`) on a few POGEMA instances: the sum of costs at
   1 and 2 threads (one refiner per thread: `--lacam-refiners` set to the threads),
   under a node budget (a function of the seed and the refiner count) and a time
   budget (what each refiner reaches varies with load).

Prints a table per part, the medians and ratios, and one JSON object (--json FILE writes
it too). On a 2-core VM the second core is shared with everything else running.

    python bench/threads.py                              # both parts
    python bench/threads.py --skip-lacam --agents 10000 --size 200 --steps 4 --repeats 3
    python bench/threads.py --skip-native --pogema mazes_64a:0,1,2 --lacam-nodes 20000
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

from rich.console import Console
from rich.table import Table


def thread_cpu() -> dict[str, float]:
    """CPU seconds of each thread of this process so far (Linux: /proc/self/task)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue  # the thread ended meanwhile
        out[tid] = (int(fields[11]) + int(fields[12])) / tick  # utime + stime
    return out


def native_part(args: argparse.Namespace) -> dict:
    from dpcn import _core
    from dpcn.solve import solve

    inst = _core.Instance.random(
        args.size, args.size, args.density, args.agents, seed=args.seed, index=0
    )
    per: dict[int, list[float]] = {1: [], 2: []}
    busiest: dict[int, list[float]] = {1: [], 2: []}
    walls: dict[int, list[float]] = {1: [], 2: []}
    socs: dict[int, list[int]] = {1: [], 2: []}
    for _ in range(args.repeats):
        for threads in (1, 2):
            # Per timestep, the CPU seconds of the busiest thread: what the timestep
            # takes when every thread has a core of its own (on a shared VM the wall
            # time also holds the waits for one).
            cpu: list[float] = []
            last = [thread_cpu()]

            def on_step(_t: int, cpu: list[float] = cpu, last: list = last) -> None:
                now = thread_cpu()
                cpu.append(max(now[k] - last[0].get(k, 0.0) for k in now))
                last[0] = now

            t0 = time.perf_counter()
            res = solve(
                inst, None, max_steps=args.steps, seed=args.seed, threads=threads, on_step=on_step
            )
            walls[threads].append(time.perf_counter() - t0)
            per[threads].append(statistics.median(res.step_s.tolist()))
            # The first callback's interval holds the set-up: leave it out.
            busiest[threads].append(statistics.median(cpu[1:] or cpu))
            socs[threads].append(int(res.pogema_soc or 0))
    med = {t: statistics.median(v) for t, v in per.items()}
    bus = {t: statistics.median(v) for t, v in busiest.items()}
    return {
        "map": f"random:{args.size}x{args.size}:{args.density}",
        "agents": args.agents,
        "steps": args.steps,
        "repeats": args.repeats,
        "load_average": os.getloadavg(),
        "step_s_median": {str(t): med[t] for t in med},
        "step_s_runs": {str(t): v for t, v in per.items()},
        "busiest_thread_cpu_s_median": {str(t): bus[t] for t in bus},
        "command_wall_s": {str(t): statistics.median(v) for t, v in walls.items()},
        "ratio_2_over_1": med[2] / med[1],
        "busiest_ratio_2_over_1": bus[2] / bus[1],
        # The plans are the same at both thread counts (the POGEMA SoC of each run).
        "same_plans": len(set(socs[1] + socs[2])) == 1,
    }


def lacam_part(args: argparse.Namespace) -> dict:
    from dpcn.solve import solve, suite_case

    rows = []
    for spec in args.pogema:
        setting, _, idx = spec.partition(":")
        family = setting.split("_")[0]
        for index in [int(i) for i in idx.split(",")]:
            case = suite_case(f"pogema-{family}", setting, index)
            for budget in ("nodes", "seconds"):
                kw = (
                    {"lacam_seconds": 0.0, "lacam_nodes": args.lacam_nodes}
                    if budget == "nodes"
                    else {"lacam_seconds": args.lacam_seconds}
                )
                soc = {}
                for threads in (1, 2):
                    res = solve(
                        case.instance,
                        "lacam",
                        max_steps=case.max_steps,
                        threads=threads,
                        lacam_refine=True,
                        lacam_refiners=threads,
                        **case.kwargs,
                        **kw,
                    )
                    soc[threads] = int(res.pogema_soc or 0) if res.solved else None
                rows.append({"setting": setting, "index": index, "budget": budget, "soc": soc})
    ratios = {
        b: [
            r["soc"][2] / r["soc"][1]
            for r in rows
            if r["budget"] == b and r["soc"][1] and r["soc"][2]
        ]
        for b in ("nodes", "seconds")
    }
    return {
        "lacam_nodes": args.lacam_nodes,
        "lacam_seconds": args.lacam_seconds,
        "rows": rows,
        "soc_ratio_2_over_1_median": {
            b: statistics.median(v) if v else None for b, v in ratios.items()
        },
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--agents", type=int, default=10_000)
    ap.add_argument("--size", type=int, default=200, help="random map of SIZE x SIZE")
    ap.add_argument("--density", type=float, default=0.1, help="obstacle density")
    ap.add_argument("--steps", type=int, default=4, help="timesteps per native run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--pogema",
        nargs="+",
        default=["mazes_64a:0,1,2", "random_64a:0,1"],
        metavar="SETTING:I,J",
        help="POGEMA one-shot settings and instance indices",
    )
    ap.add_argument("--lacam-nodes", type=int, default=20_000)
    ap.add_argument("--lacam-seconds", type=float, default=1.0)
    ap.add_argument("--skip-native", action="store_true")
    ap.add_argument("--skip-lacam", action="store_true")
    ap.add_argument("--json", metavar="FILE", help="also write the JSON here")
    args = ap.parse_args()
    console = Console(stderr=True)
    out: dict = {"argv": sys.argv[1:]}
    if not args.skip_native:
        n = native_part(args)
        out["native"] = n
        t = Table(title=f"native planner, {n['agents']} agents on {n['map']}")
        cols = ("threads", "median s / timestep", "runs (medians)", "busiest thread CPU s")
        for c in cols + ("command wall s",):
            t.add_column(c)
        for th in ("1", "2"):
            runs = ", ".join(f"{x:.3f}" for x in n["step_s_runs"][th])
            t.add_row(
                th,
                f"{n['step_s_median'][th]:.3f}",
                runs,
                f"{n['busiest_thread_cpu_s_median'][th]:.3f}",
                f"{n['command_wall_s'][th]:.1f}",
            )
        console.print(t)
        console.print(
            f"2 threads / 1 thread: wall {n['ratio_2_over_1']:.3f}, busiest thread's CPU "
            f"{n['busiest_ratio_2_over_1']:.3f}; same plans: {n['same_plans']}; load "
            f"average {n['load_average'][0]:.2f}"
        )
    if not args.skip_lacam:
        lc = lacam_part(args)
        out["lacam"] = lc
        t = Table(title="LaCAM* refinement, POGEMA SoC")
        for c in ("setting", "index", "budget", "1 thread", "2 threads"):
            t.add_column(c)
        for r in lc["rows"]:
            t.add_row(
                r["setting"], str(r["index"]), r["budget"], str(r["soc"][1]), str(r["soc"][2])
            )
        console.print(t)
        console.print(f"SoC 2 / 1 (median): {lc['soc_ratio_2_over_1_median']}")
    text = json.dumps(out)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()

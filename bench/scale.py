"""The scale suite: every League of Robot Runners example problem at its team size, one-shot
and lifelong, plus 2,000 / 5,000 / 10,000 agents on the largest map (iron_harvest, whose
agents file holds 10,000 starts), each run as its own `dpcn solve --lorr` process so that
its peak memory is its own (the child's `ru_maxrss` from `os.wait4`).

Per instance: the planner, solved or not, SoC and SoC / LB (one-shot) or throughput
(lifelong: goals per timestep), timesteps, wall time of the whole command and of the step
loop, the mean and largest time per timestep, and the peak resident memory. The problems'
goals follow the Start-Kit's round-robin task assignment (docs/solve.md); dpcn's model
is four moves and a wait: no number here is a LoRR score.

    python bench/scale.py                       # every domain, lacam and expert, lifelong 500
    python bench/scale.py --domains city,warehouse --policies lacam --json scale.json
    python bench/scale.py --domains iron_harvest --agents-ladder 2000,5000,10000

Reads `../shared/lorr-2026` (or --lorr DIR: the Start-Kit's `example_problems/`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DIR = REPO.parent / "shared" / "lorr-2026"
DOMAINS = ("maze", "random", "room", "city", "warehouse", "iron_harvest")


def problem_file(root: Path, domain: str) -> Path:
    found = sorted((root / domain).glob("*.json"))
    if not found:
        sys.exit(
            f"error: no problem JSON in {root / domain} (--lorr DIR: the Start-Kit's "
            "example_problems/)"
        )
    return found[0]


def run_one(cmd: list[str], timeout: float) -> tuple[int, float, int]:
    """(exit status, wall seconds, peak RSS bytes) of one child process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = t0 + timeout
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.perf_counter() > deadline:
            proc.kill()
            pid, status, usage = os.wait4(proc.pid, 0)
            status = -9
            break
        time.sleep(0.05)
    wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status) if status != -9 else -9
    if proc.stderr is not None:
        err = proc.stderr.read().decode(errors="replace").strip()
        proc.stderr.close()
        if code not in (0, 1) and err:
            print(f"  {' '.join(cmd[3:])}: {err.splitlines()[-1]}", file=sys.stderr)
    return code, wall, usage.ru_maxrss * 1024


def budget(args, agents: int) -> float:
    """LaCAM's budget: it needs about a node per timestep of the makespan, 0.34 s a node
    at 10,000 agents on iron_harvest (one thread), so 60 s leaves 5,000 and 10,000
    unsolved (docs/solve.md)."""
    return args.lacam_seconds or max(60.0, 0.24 * agents)


def timeout(args, agents: int) -> float:
    return args.timeout or max(900.0, budget(args, agents) + 900.0)


def team_size(problem: Path) -> int:
    """The team size a problem file names (0 where it names none: the 60 s budget)."""
    return int(json.loads(problem.read_text()).get("teamSize", 0))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--lorr", default=str(DEFAULT_DIR), help="folder of the example problems")
    p.add_argument("--domains", default=",".join(DOMAINS))
    p.add_argument("--policies", default="lacam,expert", help="dpcn solve --policy values")
    p.add_argument("--horizon", type=int, default=500, help="lifelong timesteps (0: none)")
    p.add_argument(
        "--agents-ladder",
        default="2000,5000,10000",
        help="extra team sizes on iron_harvest (first N starts of its file)",
    )
    p.add_argument(
        "--lacam-seconds",
        type=float,
        default=0.0,
        help="LaCAM's budget per instance (0: 60 s, or 0.24 s an agent where that is more)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=0.0,
        help="seconds per instance (0: 900, or LaCAM's budget plus 900 where more)",
    )
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--json", help="write the rows here")
    args = p.parse_args()

    root = Path(args.lorr)
    runs = []
    for domain in args.domains.split(","):
        prob = problem_file(root, domain)
        sizes = [None]
        if domain == "iron_harvest" and args.agents_ladder:
            sizes = [int(a) for a in args.agents_ladder.split(",")]
        for policy in args.policies.split(","):
            for n in sizes:
                runs.append((domain, prob, policy, n, False))
                if args.horizon and policy != "lacam":
                    runs.append((domain, prob, policy, n, True))
    team = {(prob, n): n or team_size(prob) for _, prob, _, n, _ in runs}
    console = Console()
    rows = []
    with Progress(
        TextColumn("{task.description:<34}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    ) as bar:
        task = bar.add_task("scale suite", total=len(runs))
        for domain, prob, policy, n, lifelong in runs:
            mode = "lifelong" if lifelong else "one-shot"
            bar.update(task, description=f"{domain} {policy} {mode} {n or ''}")
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(tmp) / "r.json"
                cmd = [
                    sys.executable,
                    "-m",
                    "dpcn.cli",
                    "solve",
                    "--lorr",
                    str(prob),
                    "--policy",
                    policy,
                    "--quiet",
                    "--json",
                    str(out),
                    "--threads",
                    str(args.threads),
                    "--lacam-seconds",
                    str(args.lacam_seconds),
                ]
                cmd[cmd.index("--lacam-seconds") + 1] = str(budget(args, team[prob, n]))
                if n is not None:
                    cmd += ["--agents", str(n)]
                if lifelong:
                    cmd += ["--lifelong", "--horizon", str(args.horizon)]
                code, wall, rss = run_one(cmd, timeout(args, team[prob, n]))
                res = json.loads(out.read_text()) if out.is_file() else {}
            steps = res.get("el")
            row = {
                "domain": domain,
                "problem": prob.name,
                "policy": policy,
                "planner": (res.get("planner") or {}).get("name"),
                "lifelong": lifelong,
                "agents": res.get("agents", n),
                "exit": code,
                "solved": res.get("solved"),
                "steps": steps,
                "soc": res.get("soc"),
                "soc_lb": res.get("soc_lb"),
                "throughput": res.get("throughput"),
                "wall_s": wall,
                "loop_s": res.get("wall_s"),
                "step_s_mean": res.get("step_s_mean"),
                "step_s_max": res.get("step_s_max"),
                "peak_rss_bytes": rss,
            }
            rows.append(row)
            bar.advance(task)

    t = Table(title="scale suite (LoRR problems, dpcn's four-move model)")
    for col in ("domain", "agents", "planner", "mode", "result", "ms/step", "wall", "RSS"):
        t.add_column(col, justify="left" if col in ("domain", "planner", "mode") else "right")
    for r in rows:
        if r["exit"] not in (0, 1):
            result = "timeout" if r["exit"] == -9 else f"exit {r['exit']}"
        elif r["lifelong"]:
            result = f"{r['throughput']:.2f}/t" if r["throughput"] is not None else "-"
        elif r["solved"]:
            result = f"SoC/LB {r['soc'] / r['soc_lb']:.3f}"
        else:
            result = "unsolved"
        ms = f"{1e3 * r['step_s_mean']:.1f}" if r["step_s_mean"] is not None else "-"
        t.add_row(
            r["domain"],
            str(r["agents"]),
            r["planner"] or r["policy"],
            "lifelong" if r["lifelong"] else "one-shot",
            result,
            ms,
            f"{r['wall_s']:.1f}s",
            f"{r['peak_rss_bytes'] / 1e6:.0f}MB",
        )
    console.print(t)
    if args.json:
        Path(args.json).write_text(
            json.dumps({"command": " ".join(sys.argv), "rows": rows}, indent=1) + "\n"
        )
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

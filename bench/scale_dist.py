"""Distance fields at scale: `dpcn solve --lorr` on the League of Robot Runners' large
problems (iron_harvest 10,000 agents, warehouse 2,500, city 600) with `--policy lacam`
and `--policy expert`, and dense against lazy fields on city 600 (`--dist-memory 0.01`
forces lazy there). Each run is one `dpcn solve` under `/usr/bin/time -v`: wall time
of the whole command, peak RSS, solved / SoC / steps from its `--json`, the planning
time per timestep, and the cells the lazy searches closed per agent.

    python bench/scale_dist.py                      # everything (about 15 minutes)
    python bench/scale_dist.py --only city --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LORR = ROOT.parent / "shared" / "lorr-2026"

# (label, domain, extra flags)
CASES = [
    ("iron_harvest 1000 lacam", "iron_harvest", ["--policy", "lacam", "--agents", "1000"]),
    ("iron_harvest 1000 expert", "iron_harvest", ["--policy", "expert", "--agents", "1000"]),
    ("iron_harvest 10000 lacam", "iron_harvest", ["--policy", "lacam"]),
    # 1024 timesteps (the default limit of a map this size) take longer than a bench
    # should: the first 100, for the time per timestep
    ("iron_harvest 10000 expert", "iron_harvest", ["--policy", "expert", "--max-steps", "100"]),
    ("warehouse 2500 lacam", "warehouse", ["--policy", "lacam"]),
    ("warehouse 2500 expert", "warehouse", ["--policy", "expert"]),
    ("warehouse 2500 lacam lazy", "warehouse", ["--policy", "lacam", "--dist-memory", "0.1"]),
    ("warehouse 2500 expert lazy", "warehouse", ["--policy", "expert", "--dist-memory", "0.1"]),
    ("city 600 lacam", "city", ["--policy", "lacam"]),
    ("city 600 expert", "city", ["--policy", "expert"]),
    ("city 600 lacam lazy", "city", ["--policy", "lacam", "--dist-memory", "0.01"]),
    ("city 600 expert lazy", "city", ["--policy", "expert", "--dist-memory", "0.01"]),
]


def problem(domain: str) -> Path:
    (path,) = (LORR / domain).glob("*.json")
    return path


def tree_rss_gb(pid: int) -> float:
    """Resident memory of `pid` and its children (Linux /proc), in GB."""
    total = 0
    for p in [pid, *children(pid)]:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) * 1024
        except OSError:
            pass
    return total / 1e9


def children(pid: int) -> list[int]:
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return []
    return [int(k) for k in kids] + [g for k in kids for g in children(int(k))]


def run(domain: str, flags: list[str], timeout: float, rss_limit_gb: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "m.json"
        cmd = [sys.executable, "-m", "dpcn.cli", "solve", "--lorr", str(problem(domain))]
        cmd += [*flags, "--quiet", "--json", str(out)]
        proc = subprocess.Popen(
            ["/usr/bin/time", "-v", *cmd],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        t0, stopped = time.perf_counter(), None
        while proc.poll() is None:
            time.sleep(1.0)
            gb, s = tree_rss_gb(proc.pid), time.perf_counter() - t0
            if gb > rss_limit_gb or s > timeout:
                stopped = f"stopped at {gb:.1f} GB after {s:.0f} s"
                for k in children(proc.pid):
                    os.kill(k, signal.SIGKILL)
        _, err = proc.communicate()
        r = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
        if stopped:
            return {"command": "dpcn solve " + " ".join(cmd[4:-3]), "error": stopped}
        wall = re.search(r"Elapsed \(wall clock\) time.*: (?:(\d+):)?(\d+):([\d.]+)", r.stderr)
        rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr)
        row: dict = {
            "command": "dpcn solve " + " ".join(cmd[4:-3]),
            "exit": r.returncode,
            "wall_s": None,
            "peak_rss_mb": int(rss.group(1)) / 1024 if rss else None,
        }
        if wall:
            h, m, s = wall.groups()
            row["wall_s"] = int(h or 0) * 3600 + int(m) * 60 + float(s)
        if not out.exists():
            row["error"] = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "no output"
            return row
        m = json.loads(out.read_text())
        d = m.get("dist_fields") or {}
        row.update(
            solved=m["solved"],
            on_goal=m["on_goal"],
            agents=m["agents"],
            soc=m["soc"],
            soc_lb=m["soc_lb"],
            steps=m["el"],
            lacam_end=m["lacam_end"],
            step_ms_mean=m["step_s_mean"] * 1e3,
            step_ms_max=m["step_s_max"] * 1e3,
            solve_wall_s=m["wall_s"],
            setup_s=m["setup_s"],
            lazy=d.get("lazy"),
            expanded_per_agent=d.get("expanded", 0) / max(m["agents"], 1),
            dist_mb=d.get("bytes", 0) / 1e6,
        )
        return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="run the cases whose label contains this")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per run")
    ap.add_argument(
        "--rss-limit", type=float, default=12.0, help="GB of memory at which a run is stopped"
    )
    ap.add_argument("--json", help="also write the rows here")
    args = ap.parse_args()
    rows = []
    for label, domain, flags in CASES:
        if args.only and args.only not in label:
            continue
        row = {"case": label, **run(domain, flags, args.timeout, args.rss_limit)}
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    head = (
        "| case | fields | wall (command) | peak RSS | solved (on goal) | SoC / LB | steps"
        " | ms per step | cells searched per agent |"
    )
    print(head)
    print("|" + " --- |" * 9)
    for r in rows:
        if "solved" not in r:
            print(f"| {r['case']} | | | | {r.get('error', '')} | | | | |")
            continue
        soc = f"{r['soc']} / {r['soc_lb']}" if r["solved"] else f"- / {r['soc_lb']}"
        print(
            f"| {r['case']} | {'lazy' if r['lazy'] else 'dense'} | {r['wall_s']:.1f} s"
            f" | {r['peak_rss_mb']:,.0f} MB | {'yes' if r['solved'] else 'no'} ({r['on_goal']})"
            f" | {soc} | {r['steps']} | {r['step_ms_mean']:.1f} | {r['expanded_per_agent']:,.0f} |"
        )
    print(json.dumps(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()

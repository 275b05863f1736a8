"""Peak resident memory of the full native planner (intention network + PNSE) on 850
agents of warehouse-10-20-10-2-2 (the native engine's target: under 200 MB), headless
(`dpcn-rollout`) and through Python (`dpcn solve --engine native`), each in its own
child process whose peak RSS (ru_maxrss) the kernel reports when it ends.

    cargo build --release -p dpcn-core --bin dpcn-rollout
    python bench/native_rss.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

from dpcn.checkpoints import INTENTION, PNSE
from dpcn.eval.suites import default_maps_dir

ROOT = Path(__file__).resolve().parents[1]
TARGET_MB = 200


def peak_rss_mb(cmd: list[str]) -> tuple[float, int, str]:
    """(peak RSS in MB, exit code, stdout) of `cmd` alone: wait4 gives this child's
    own resource usage, not the maximum over all children so far."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    out = p.stdout.read() if p.stdout else ""
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_maxrss / 1024, p.returncode, out  # Linux: ru_maxrss in KiB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--agents", type=int, default=850)
    ap.add_argument("--scen", type=int, default=1, help="warehouse-...-random-K.scen")
    ap.add_argument("--rollout", default=str(ROOT / "target/release/dpcn-rollout"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    maps = default_maps_dir()
    if maps is None:
        sys.exit("no MovingAI maps: set DPCN_MAPS or put the benchmark in ../shared")
    m = maps / "warehouse-10-20-10-2-2.map"
    s = maps / f"warehouse-10-20-10-2-2-random-{args.scen}.scen"
    common = ["--map", str(m), "--scen", str(s), "--agents", str(args.agents), "--threads", "1"]
    weights = [str(INTENTION.with_suffix(".safetensors")), str(PNSE.with_suffix(".safetensors"))]
    runs = {
        "dpcn-rollout (headless)": [
            args.rollout,
            *common,
            "--policy",
            f"checkpoint:{weights[0]}",
            "--winner",
            "pnse",
            "--pnse",
            weights[1],
            "--envs",
            "1",
            "--episodes",
            "1",
            "--json",
        ],
        "dpcn solve --engine native": [
            sys.executable,
            "-m",
            "dpcn.cli",
            "solve",
            *common,
            "--engine",
            "native",
            "--quiet",
        ],
    }
    rows = []
    for name, cmd in runs.items():
        mb, rc, out = peak_rss_mb(cmd)
        solved = None
        if "--json" in cmd and out.strip():
            solved = bool(json.loads(out.strip().splitlines()[-1])["solved"])
        elif rc in (0, 1):
            solved = rc == 0  # dpcn solve: exit 0 solved, 1 not solved
        rows.append({"run": name, "peak_rss_mb": mb, "exit": rc, "solved": solved})
    table = Table(title=f"{args.agents} agents, {s.name}, full native planner: peak RSS")
    for col in ("run", "peak RSS (MB)", f"< {TARGET_MB} MB", "solved"):
        table.add_column(col)
    for r in rows:
        ok = "yes" if r["peak_rss_mb"] < TARGET_MB else "no"
        table.add_row(r["run"], f"{r['peak_rss_mb']:.0f}", ok, str(r["solved"]))
    Console().print(table)
    if args.json:
        print(json.dumps({"meta": vars(args), "rows": rows}))


if __name__ == "__main__":
    main()

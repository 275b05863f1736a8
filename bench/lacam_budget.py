"""LaCAM's budget per solve on instances without a plan: wall time and peak memory of
`dpcn solve` until it says "no solution within the budget".

    nice python bench/lacam_budget.py

Cases: two agents swapping the ends of a 1x3000 corridor (infeasible: the search could
explore ~9e6 configurations) and three agents on a 2x2 block where two must trade places
(unsolvable, exhausted at once); `--planner lacam` and `--shield lacam`, each with
`--lacam-seconds` 1 and 0 (0: no time limit, the node limit of 1e6 ends it). Each run is
its own process (`dpcn solve --quiet`); its wall time includes the interpreter's start
and imports (about a second with torch for the shield), peak memory is the child's
maximum resident set (`wait4`).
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

import numpy as np

from dpcn import _core

CASES = {
    "corridor 1x3000 swap": (np.zeros((1, 3000), bool), [[0, 0], [0, 2999]], [[0, 2999], [0, 0]]),
    "2x2 block, two trade places": (
        np.zeros((2, 2), bool),
        [[0, 0], [0, 1], [1, 1]],
        [[0, 1], [0, 0], [1, 1]],
    ),
}


def run(cmd: list[str]) -> tuple[int, float, float, bool]:
    """(exit code, wall s, peak RSS MB, said "no solution within the budget") of one
    child process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = p.stdout.read() if p.stdout else ""
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    said = "no solution within the budget" in " ".join(out.split())
    return p.returncode, wall, usage.ru_maxrss / 1024, said


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", default="1,0", help="--lacam-seconds values (default 1,0)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    print("| case | planner | --lacam-seconds | exit | wall s | peak MB | says no solution |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for name, (blocked, starts, goals) in CASES.items():
            inst = _core.Instance.from_arrays(blocked, starts, goals)
            m, s = Path(tmp) / "case.map", Path(tmp) / "case.scen"
            inst.write(str(m), str(s))
            for planner in (["--planner", "lacam"], ["--shield", "lacam", "--engine", "native"]):
                for sec in args.seconds.split(","):
                    cmd = [sys.executable, "-m", "dpcn.cli", "solve", "--map", str(m)]
                    cmd += ["--scen", str(s), "--agents", str(len(starts)), "--quiet"]
                    cmd += [*planner, "--lacam-seconds", sec]
                    rc, wall, mb, said = run(cmd)
                    label = " ".join(planner[:2])
                    rows.append(
                        {"case": name, "planner": label, "seconds": float(sec), "exit": rc}
                        | {"wall_s": wall, "peak_mb": mb, "no_solution": said}
                    )
                    says = "yes" if said else "NO"
                    print(f"| {name} | {label} | {sec} | {rc} | {wall:.2f} | {mb:.0f} | {says} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()

"""`dpcn validate --lifelong`: a lifelong plan of `dpcn solve --lifelong --out` is valid
(no agent need end on a goal), its goals are replayed as the run handed them out and must
add up to the header's goals_reached; a tampered count, another seed or a plan that
collides is invalid."""

from __future__ import annotations

import subprocess
import sys

from dpcn import _core


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dpcn.cli", *args], capture_output=True, text=True)


def test_a_lifelong_plan_validates_and_a_wrong_count_or_seed_does_not(tmp_path):
    inst = _core.Instance.random(20, 20, 0.2, 24, seed=3, index=0)
    m, s = tmp_path / "m.map", tmp_path / "m.scen"
    inst.write(str(m), str(s))
    plan = tmp_path / "plan.txt"
    files = ["--map", str(m), "--scen", str(s)]
    r = cli("solve", *files, "--agents", "24", "--planner", "expert", "--lifelong",
            "--horizon", "60", "--seed", "5", "--quiet", "--out", str(plan))  # fmt: skip
    assert r.returncode == 0, r.stderr
    ok = cli("validate", *files, "--lifelong", str(plan))
    assert ok.returncode == 0 and "goals reached" in ok.stdout, ok.stdout + ok.stderr
    # without --lifelong the agents are not on their first goals: invalid, as before
    assert cli("validate", *files, str(plan)).returncode == 1
    # goals drawn from another seed are other goals
    other = cli("validate", *files, "--lifelong", "--seed", "6", str(plan))
    assert other.returncode == 1 and "goals_reached=" in other.stdout, other.stdout
    text = plan.read_text()
    claimed = next(line for line in text.splitlines() if line.startswith("goals_reached="))
    n = int(claimed.split("=")[1])
    assert n > 0
    plan.write_text(text.replace(claimed, f"goals_reached={n + 1}"))
    bad = cli("validate", *files, "--lifelong", str(plan))
    assert bad.returncode == 1 and f"goals_reached={n + 1}" in bad.stdout, bad.stdout
    # two agents in one cell: the core's checker names them
    lines = text.replace(claimed, claimed).splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("1:"))
    cells = lines[k].split(":", 1)[1].split("),(")
    cells[1] = cells[0].lstrip("(")
    lines[k] = "1:(" + "),(".join(c.lstrip("(") for c in cells)
    plan.write_text("\n".join(lines) + "\n")
    crash = cli("validate", *files, "--lifelong", str(plan))
    assert crash.returncode == 1 and "invalid" in crash.stdout, crash.stdout + crash.stderr

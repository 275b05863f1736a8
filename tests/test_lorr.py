"""League of Robot Runners problems in dpcn's model (`dpcn solve --lorr`): every example
problem of `../shared/lorr-2026` reads at its team size, one-shot plans are valid, and a
lifelong run hands each agent the errands of its round-robin tasks in order. Without the
files (a user's clone) the tests skip and say so; `dpcn_core::lorr`'s own tests build
small problems."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dpcn import _core
from dpcn.solve import solve

LORR = Path(__file__).resolve().parents[2] / "shared" / "lorr-2026"
pytestmark = pytest.mark.skipif(
    not LORR.is_dir(), reason=f"the LoRR example problems are not at {LORR}"
)
#: domain -> (team, height, width), from the copies' README
DOMAINS = {
    "city": (600, 256, 256),
    "iron_harvest": (10000, 1912, 1800),
    "warehouse": (2500, 140, 500),
    "random": (400, 64, 64),
    "room": (150, 64, 64),
    "maze": (40, 32, 32),
}


def problem(domain: str) -> Path:
    (path,) = (LORR / domain).glob("*.json")
    return path


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_example_problem_reads_at_its_team_size(domain):
    team, h, w = DOMAINS[domain]
    # iron_harvest's 10,000 need 172 GB of full distance fields (refused, below): 400 fit
    team = min(team, 400) if domain == "iron_harvest" else team
    inst = _core.Instance.from_lorr(
        str(problem(domain)), team if domain == "iron_harvest" else None
    )
    assert (inst.agents, inst.height, inst.width) == (team, h, w)
    goals = {tuple(g) for g in inst.goals}
    assert len(goals) == team  # first goals differ
    spec = json.loads(problem(domain).read_text())
    agents = (problem(domain).parent / spec["agentFile"]).read_text().split("\n")
    first = next(int(x) for x in agents if x.strip() and not x.startswith("#") and x != agents[0])
    assert tuple(inst.starts[0]) == divmod(first, w) or agents[0].startswith("#")


def test_a_one_shot_plan_is_valid():
    inst = _core.Instance.from_lorr(str(problem("maze")))
    res = solve(inst, "lacam")
    assert res.solved
    inst.validate_solution(res.paths)


def test_lifelong_agents_follow_their_round_robin_tasks():
    path = problem("maze")
    spec = json.loads(path.read_text())
    lines = [
        x
        for x in (path.parent / spec["taskFile"]).read_text().split("\n")
        if x.strip() and not x.startswith("#")
    ][1:]
    tasks = [[int(c) for c in x.split(",")] for x in lines]
    inst = _core.Instance.from_lorr(str(path))
    n, w = inst.agents, inst.width
    res = solve(inst, "expert", lifelong=True, max_steps=120, source=_core.Source.lorr(str(path)))
    assert res.goals_reached > n
    for i, reached in enumerate(res.goal_sequences):
        seq = [c for k in range(i, len(tasks), n) for c in tasks[k]]
        cells = [int(r) * w + int(c) for _, r, c in reached]
        # the leading errands another agent holds as its first goal are skipped
        start = seq.index(int(inst.goals[i][0]) * w + int(inst.goals[i][1]))
        assert cells == seq[start : start + len(cells)], i


def test_solve_cli_reads_a_problem(tmp_path):
    out = tmp_path / "m.json"
    subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "solve", "--lorr", str(problem("maze")),
         "--planner", "lacam", "--quiet", "--json", str(out)],
        check=True, capture_output=True,
    )  # fmt: skip
    m = json.loads(out.read_text())
    assert m["solved"] and m["agents"] == 40 and m["lorr"] == str(problem("maze"))
    assert np.isclose(m["el_over_lb"], m["el"] / m["el_lb"])


def test_ten_thousand_agents_that_do_not_fit_are_a_clear_error_not_an_abort(tmp_path):
    """iron_harvest at its team of 10,000: one full distance field per goal would need
    about 172 GB; the problem is refused as it is read, naming the memory needed (exit 2,
    no Rust abort)."""
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "solve", "--lorr", str(problem("iron_harvest")),
         "--planner", "lacam", "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert "10000 agents" in r.stderr and "172.1 GB" in r.stderr, r.stderr

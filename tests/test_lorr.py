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
    inst = _core.Instance.from_lorr(str(problem(domain)))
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


def test_lazy_distance_fields_plan_what_dense_ones_plan():
    """A budget below the dense fields (random-64-64-10, 400 agents: 7.4 MB dense) makes
    them lazy; LaCAM and the PIBT expert read the same exact distances, so the plans are
    the same, step by step."""
    inst = _core.Instance.from_lorr(str(problem("random")), 200)
    for planner in ("lacam", "expert"):
        dense = solve(inst, planner, max_steps=300)
        lazy = solve(inst, planner, max_steps=300, dist_memory=1_000_000)
        assert dense.dist_fields["lazy"] is False and lazy.dist_fields["lazy"] is True
        assert lazy.dist_fields["expanded"] > 0 and dense.dist_fields["expanded"] == 0
        assert dense.solved and lazy.solved, planner
        assert np.array_equal(dense.paths, lazy.paths), planner
        inst.validate_solution(lazy.paths)


def test_the_dist_memory_flag_default_is_the_cores():
    from dpcn.commands.solve import DIST_MEMORY_DEFAULT_GB

    assert DIST_MEMORY_DEFAULT_GB * 1e9 == _core.DIST_MEMORY_DEFAULT


def test_a_large_map_past_the_budget_gets_lazy_distance_fields(tmp_path):
    """iron_harvest (3.4M cells), 1,000 agents under a 1 GB budget: full fields would
    need 17.2 GB, so they are lazy, each goal searched as far as PIBT asks (about 15 s
    and 1 GB here; the team of 10,000 takes minutes and about 11 GB before its first
    timestep: bench/scale_dist.py, docs/solve.md)."""
    out = tmp_path / "m.json"
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "solve", "--lorr", str(problem("iron_harvest")),
         "--agents", "1000", "--planner", "expert", "--max-steps", "3", "--dist-memory", "1",
         "--quiet", "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr  # not solved in 3 timesteps, but planned
    m = json.loads(out.read_text())
    assert m["agents"] == 1000 and m["collisions"] == 0 and m["el"] == 3
    d = m["dist_fields"]
    assert d["lazy"] and d["fields"] == 1000 and 0 < d["expanded"] and d["bytes"] < 2e9, d


def test_a_budget_even_lazy_fields_exceed_is_a_clear_error_not_an_abort():
    """--dist-memory below what lazy fields need at least (the map's per-cell tables,
    182 MB on iron_harvest): refused naming the memory needed, the limit and the flag
    (exit 2, no Rust abort)."""
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "solve", "--lorr", str(problem("iron_harvest")),
         "--planner", "lacam", "--quiet", "--dist-memory", "0.01"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    err = " ".join(r.stderr.split())
    assert "10000 agents" in err and "172.1 GB" in err, err
    assert "0.010 GB" in err and "--dist-memory" in err and "Traceback" not in err, err

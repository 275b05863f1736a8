"""`dpcn solve --suite S --settings X --instance K`: one instance of an eval suite played
alone gives exactly the record `dpcn eval` made for that index (same instance, seed and
draws, sampled pure DPCN included), one-shot and lifelong, with POGEMA's sum of costs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from dpcn.eval.planner import RunOptions
from dpcn.eval.pogema import default_dir
from dpcn.eval.runner import run_setting
from dpcn.eval.suites import get_suite, select_settings


def solve_cli(tmp_path, *flags: str) -> dict:
    out = tmp_path / "m.json"
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "solve", *flags, "--quiet", "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode in (0, 1), r.stderr  # 1: not solved
    return json.loads(out.read_text())


def eval_records(suite: str, setting: str, n: int, **planner) -> list[dict]:
    s = select_settings(get_suite(suite), [setting], n)[0]
    opt = RunOptions(suite=suite, lifelong=get_suite(suite).lifelong, **planner)
    return run_setting(s, opt)["per_instance"]


def test_a_random_suites_instance_alone_is_evals_record(tmp_path):
    recs = eval_records("paper-random", "32a_30x30_d30", 4, policy="learned")
    for k in (0, 3):
        m = solve_cli(tmp_path, "--suite", "paper-random", "--settings", "32a_30x30_d30",
                      "--instance", str(k))  # fmt: skip
        r = recs[k]
        assert (m["solved"], m["el"], m["tm"]) == (r["solved"], r["steps"], r["moves"]), k


needs_pogema = pytest.mark.skipif(
    default_dir() is None, reason="the POGEMA benchmark files are not here (dpcn maps get pogema)"
)


@needs_pogema
def test_a_pogema_instance_alone_is_evals_record_with_pogemas_sum_of_costs(tmp_path):
    recs = eval_records("pogema-mazes", "mazes_64a", 3, policy="learned")
    m = solve_cli(tmp_path, "--suite", "pogema-mazes", "--settings", "mazes_64a", "--instance", "2")
    r = recs[2]
    assert (m["solved"], m["el"], m["tm"]) == (r["solved"], r["steps"], r["moves"])
    assert (m["pogema_soc"], m["pogema_makespan"]) == (r["soc"], r["makespan"])
    if not m["solved"]:
        assert m["soc"] > m["pogema_soc"]  # T + 1 against POGEMA's T for agents off goal


@needs_pogema
def test_a_lifelong_pogema_instance_alone_is_evals_record(tmp_path):
    recs = eval_records("pogema-lifelong-warehouse", "warehouse_32a", 2, policy="expert")
    m = solve_cli(tmp_path, "--suite", "pogema-lifelong-warehouse", "--settings",
                  "warehouse_32a", "--instance", "1", "--planner", "expert")  # fmt: skip
    assert (m["goals_reached"], m["tm"]) == (recs[1]["goals_reached"], recs[1]["moves"])


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--suite", "paper-random"], "needs --settings"),
        (["--suite", "paper-random", "--settings", "nope"], "has no setting 'nope'"),
        (["--suite", "paper-random", "--settings", "32a_30x30_d30", "--instance", "999"],
         "--instance 999: 32a_30x30_d30 has"),
        (["--suite", "paper-random", "--settings", "32a_30x30_d30", "--agents", "3"],
         "drop --map"),
        (["--settings", "32a_30x30_d30"], "pick an instance of --suite"),
    ],
)  # fmt: skip
def test_bad_suite_flags_are_clear_errors(flags, message):
    r = subprocess.run([sys.executable, "-m", "dpcn.cli", "solve", *flags, "--quiet"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 2 and message in r.stderr, r.stderr


@pytest.mark.skipif(default_dir() is None, reason="POGEMA benchmark files absent")
def test_the_scatter_never_costs_a_plan_the_plain_search_finds():
    # POGEMA mazes, 64 agents, instance 107: the scatter-guided search needs far more
    # nodes for a first plan than the plain one; under a node budget it starts over as
    # the plain search at SCATTER_SHARE of it and follows the plain search's plan.
    from dpcn.solve import solve, suite_case

    case = suite_case("pogema-mazes", "mazes_64a", 107)

    def run(**kw):
        return solve(case.instance, "lacam", max_steps=128, **case.kwargs, lacam_seconds=0.0, **kw)

    plain = run(lacam_nodes=2000, lacam_scatter=False)
    assert plain.solved
    for nodes in (2000, 10000):
        got = run(lacam_nodes=nodes)
        assert got.solved, nodes
        assert (got.el, got.soc) == (plain.el, plain.soc), nodes
        assert (got.paths == plain.paths).all(), nodes

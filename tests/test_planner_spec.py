"""One planner specification: the core's defaults and checks reach every entry point
(`dpcn eval`, `dpcn solve`, `dpcn-rollout`, `dpcn rollout`, the Python API) unchanged."""

import dataclasses
import json
import subprocess
from pathlib import Path

import pytest

from dpcn import _core
from dpcn.cli import build_parser, main
from dpcn.eval import EvalError
from dpcn.eval.planner import PLANNER_DEFAULTS, PLANNER_FIELDS, RunOptions
from dpcn.eval.suites import get_suite
from dpcn.solve import solve

ROOT = Path(__file__).resolve().parents[1]
BUDGET = ("lacam_seconds", "lacam_nodes")


def budget(planner: dict) -> tuple:
    return tuple(planner[k] for k in BUDGET)


def test_every_entry_point_reports_the_cores_one_lacam_budget(tmp_path):
    core = budget(_core.PLANNER_DEFAULTS)
    reported = {"python RunOptions": budget(RunOptions(suite="x").planner())}

    inst = _core.Instance.random(10, 10, 0.1, 4, seed=3, index=0)
    reported["python solve()"] = budget(solve(inst, "lacam").spec)

    m, s = tmp_path / "i.map", tmp_path / "i-random-1.scen"
    inst.write(str(m), str(s))
    js = tmp_path / "solve.json"
    rc = main(
        ["solve", "--map", str(m), "--scen", str(s), "--agents", "4", "--planner", "lacam"]
        + ["--json", str(js), "--quiet"]
    )
    assert rc == 0
    reported["dpcn solve"] = budget(json.loads(js.read_text())["planner"])

    setting = get_suite("quick").settings[0].name
    ev = tmp_path / "eval.json"
    rc = main(
        ["eval", "--suite", "quick", "--settings", setting, "--instances", "1"]
        + ["--policy", "lacam", "--json", str(ev), "--quiet"]
    )
    assert rc == 0
    reported["dpcn eval"] = budget(json.loads(ev.read_text())["config"]["planner"])

    r = subprocess.run(
        [str(ROOT / ".venv" / "bin" / "dpcn"), "rollout", "--policy", "lacam", "--agents", "4"]
        + ["--envs", "1", "--episodes", "1", "--json"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    reported["dpcn rollout"] = budget(json.loads(r.stdout.splitlines()[-1])["planner"])

    exe = ROOT / "target" / "release" / "dpcn-rollout"
    if exe.is_file():
        r = subprocess.run(
            [str(exe), "--policy", "lacam", "--agents", "4", "--envs", "1", "--episodes", "1"]
            + ["--json"],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stderr
        reported["dpcn-rollout"] = budget(json.loads(r.stdout.splitlines()[-1])["planner"])
    else:
        pytest.fail("dpcn-rollout is not built: run `bash scripts/dev.sh test`")
    assert all(b == core for b in reported.values()), reported


def test_run_options_holds_every_field_of_the_cores_spec_with_its_default():
    fields = {f.name: f for f in dataclasses.fields(RunOptions)}
    assert set(PLANNER_FIELDS) == set(_core.PLANNER_DEFAULTS)
    for k in PLANNER_FIELDS:
        assert k in fields, f"RunOptions lacks the planner field {k}"
        if k not in ("policy", "winner"):  # the library's documented defaults
            assert fields[k].default == PLANNER_DEFAULTS[k], k
    # No winner named: the core's rule for the policy.
    assert RunOptions(suite="x", policy="greedy").winner == "max-id"
    assert RunOptions(suite="x", policy="learned").winner == "pnse"


def test_eval_and_solve_take_the_same_planner_flags():
    sub = build_parser()._subparsers._group_actions[0].choices  # noqa: SLF001

    def flags(cmd):
        return {
            a.dest: (a.default, tuple(a.choices or ()))
            for a in sub[cmd]._actions
            if a.dest in PLANNER_FIELDS or a.dest in ("argmax", "mode")
        }

    ev, so = flags("eval"), flags("solve")
    assert ev == so
    assert ev["mode"] == flags("rollout")["mode"] == ("test", tuple(_core.MODES))
    assert set(ev) >= set(PLANNER_FIELDS) - {"sample", "lacam_swap"}
    assert ev["shield"][1] == tuple(_core.SHIELDS)
    assert ev["engine"][1] == tuple(_core.ENGINES)


def test_a_refused_combination_says_the_same_everywhere():
    msg = "the LaCAM shield evaluates the intention network"
    with pytest.raises(_core.ConfigError, match=msg):
        _core.PlannerSpec(policy="greedy", shield="lacam")
    with pytest.raises(EvalError, match=msg):
        RunOptions(suite="x", policy="greedy", shield="lacam").spec()
    exe = ROOT / "target" / "release" / "dpcn-rollout"
    r = subprocess.run(
        [str(exe), "--policy", "lacam", "--shield", "lacam"], capture_output=True, text=True
    )
    assert r.returncode == 2 and msg in r.stderr, r.stderr
    with pytest.raises(_core.ConfigError, match="unknown field"):
        _core.PlannerSpec(shiled="pibt")

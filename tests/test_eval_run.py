"""End to end: `dpcn eval --suite quick` (small), determinism, CLI wiring."""

import json

import pytest

from dpcn.eval import EvalError
from dpcn.eval.planner import RunOptions, check_options
from dpcn.eval.results import validate
from dpcn.eval.runner import run_setting
from dpcn.eval.suites import get_suite, select_settings


def run_quick(seed, winner="max-id", instances=3, envs=16, threads=0):
    opt = RunOptions(suite="quick", seed=seed, winner=winner, envs=envs, threads=threads)
    return [run_setting(s, opt) for s in select_settings(get_suite("quick"), None, instances)]


def strip_time(records):
    timed = ("et", "wall_s")
    return [
        [{k: v for k, v in r.items() if k not in timed} for r in s["per_instance"]] for s in records
    ]


def test_quick_is_deterministic_and_collision_free():
    a = run_quick(3, winner="random")
    b = run_quick(3, winner="random")
    assert strip_time(a) == strip_time(b)
    # the same instances however many envs and threads run them
    c = run_quick(3, winner="random", envs=2, threads=1)
    assert strip_time(a) == strip_time(c)
    for s in a:
        assert s["instances"] == 3 and s["collisions"] == 0
        assert [r["index"] for r in s["per_instance"]] == [0, 1, 2]
        assert all(r["et"] > 0 for r in s["per_instance"])
        assert s["et"] == pytest.approx(s["wall_s"] / 3)


def test_unavailable_choices_fail_clearly(tmp_path):
    with pytest.raises(EvalError, match=r"no checkpoint at .*x\.pt"):
        check_options(RunOptions(suite="quick", policy="checkpoint:x.pt"))
    with pytest.raises(EvalError, match=r"unknown --policy 'clever'"):
        check_options(RunOptions(suite="quick", policy="clever"))
    with pytest.raises(EvalError, match=r"use --policy learned or checkpoint"):
        check_options(RunOptions(suite="quick", winner="pnse"))
    ck = tmp_path / "intention.pt"
    ck.write_bytes(b"")  # only its existence is checked up front
    with pytest.raises(EvalError, match=r"no PNSE checkpoint at .*nope\.pt"):
        check_options(
            RunOptions(suite="quick", policy=f"checkpoint:{ck}", winner="pnse", pnse="nope.pt")
        )


def test_cli_quick_end_to_end(tmp_path, capsys):
    from dpcn.cli import main

    js, cs = tmp_path / "r.json", tmp_path / "r.csv"
    rc = main(
        [
            "eval",
            "--suite",
            "quick",
            "--instances",
            "3",
            "--winner",
            "hr",
            "--quiet",
            "--json",
            str(js),
            "--csv",
            str(cs),
        ]
    )
    assert rc in (0, None)
    res = json.loads(js.read_text())
    assert validate(res) == []
    assert res["config"]["winner"] == "hr" and res["config"]["suite"] == "quick"
    assert [s["setting"] for s in res["settings"]] == [
        "16a_20x20_d00",
        "16a_20x20_d15",
        "16a_20x20_d30",
    ]
    assert all(len(s["per_instance"]) == 3 for s in res["settings"])
    assert cs.read_text().count("\n") == 4
    for s in res["settings"]:
        per = s["per_instance"]
        assert all(0 <= r["on_goal"] <= r["agents"] for r in per)
        assert all(r["on_goal"] == r["agents"] for r in per if r["solved"])
        short = [r["agents"] - r["on_goal"] for r in per if not r["solved"]]
        assert s["off_goal_unsolved"] == (sum(short) / len(short) if short else None)
    out = capsys.readouterr().out
    assert "16a_20x20_d30" in out


def test_cli_refuses_pnse_without_a_network(capsys):
    from dpcn.cli import main

    rc = main(["eval", "--suite", "quick", "--policy", "greedy", "--winner", "pnse", "--quiet"])
    assert rc == 2
    assert "hidden states" in capsys.readouterr().err  # the one handler: stderr


def plot_config():
    """The config of a hand-made quick-suite result for the plot tests."""
    return {
        "suite": "quick",
        "seed": 0,
        "policy": "greedy",
        "winner": "max-id",
        "mode": "test",
        "threads": 0,
        "envs": 16,
        "sample": True,
        "fov": 3,
        "instances": 2,
        "settings": None,
        "command": "dpcn eval",
        "versions": {"dpcn": None, "python": "3", "numpy": "2", "platform": "x"},
    }


def test_plot(tmp_path):
    pytest.importorskip("matplotlib")
    from dpcn.eval.plot import plot_results
    from dpcn.eval.results import make_result, write_json

    cfg = plot_config()
    recs = run_quick(0, instances=2)
    paths = []
    for w in ("max-id", "hr"):
        p = tmp_path / f"{w}.json"
        write_json(p, make_result({**cfg, "winner": w}, recs))
        paths.append(p)
    abl = tmp_path / "abl.json"
    write_json(abl, make_result({**cfg, "suite": "ablation"}, recs))
    files = plot_results([*paths, abl], tmp_path / "plots")
    names = sorted(f.name for f in files)
    assert names == ["ablation.png", "et_by_density.png", "sr_by_density.png"]
    assert all(f.stat().st_size > 1000 for f in files)


def test_cli_max_steps_on_a_suite_keeps_the_instances(tmp_path):
    """--max-steps with --suite: the same instances and random streams under another T,
    so the episodes match timestep for timestep up to the shorter limit: what the short
    run solved, the long one solved in as many steps."""
    from dpcn.cli import main

    runs = {}
    for t in (8, 256):
        js = tmp_path / f"r{t}.json"
        args = ["eval", "--suite", "quick", "--settings", "16a_20x20_d30", "--instances", "6"]
        args += ["--policy", "greedy", "--winner", "max-id", "--argmax", "--quiet"]
        assert main([*args, "--max-steps", str(t), "--json", str(js)]) in (0, None)
        runs[t] = json.loads(js.read_text())["settings"][0]
    short, long = runs[8], runs[256]
    assert (short["max_steps"], long["max_steps"]) == (8, 256)
    assert all(r["steps"] <= 8 for r in short["per_instance"])
    assert [r["el_lb"] for r in short["per_instance"]] == [r["el_lb"] for r in long["per_instance"]]
    for a, b in zip(short["per_instance"], long["per_instance"], strict=True):
        if a["solved"]:
            assert b["solved"] and b["steps"] == a["steps"]
        else:
            assert b["steps"] > 8
    assert long["sr"] > short["sr"]


def test_plot_draws_an_own_map_eval_and_leaves_no_empty_folder(tmp_path):
    pytest.importorskip("matplotlib")
    from dpcn import _core
    from dpcn.cli import main
    from dpcn.eval.plot import plot_results

    inst = _core.Instance.random(12, 12, 0.1, 6, seed=1, index=0)
    m, s = tmp_path / "mine.map", tmp_path / "mine-random-1.scen"
    inst.write(str(m), str(s))
    js = tmp_path / "mine.json"
    rc = main(
        ["eval", "--map", str(m), "--scen", str(s), "--agents", "2,4,6"]
        + ["--policy", "greedy", "--json", str(js), "--quiet"]
    )
    assert rc == 0
    files = plot_results([js], tmp_path / "plots")
    assert [f.name for f in files] == ["mine_by_agents.png"]
    assert files[0].stat().st_size > 1000
    # A result with nothing to draw: a clear error, and no folder left behind.
    with pytest.raises(EvalError, match="nothing to plot"):
        plot_results([_one_setting(tmp_path)], tmp_path / "empty")
    assert not (tmp_path / "empty").exists()


def _one_setting(tmp_path):
    from dpcn.eval.results import make_result, write_json

    cfg = plot_config()
    recs = run_quick(0, instances=2)[:1]
    p = tmp_path / "one.json"
    write_json(p, make_result(cfg, recs))
    return p

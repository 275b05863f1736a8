"""`dpcn eval` keeps finished settings: SIGINT after the first one leaves a partial JSON
("complete": false), `--resume` finishes it, and the result equals an uninterrupted run
(up to wall-clock fields)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # end-to-end: real processes, seconds each

ROOT = Path(__file__).resolve().parents[1]
# Three settings of 20x20 maps.
ARGS = ["eval", "--suite", "quick", "--instances", "24", "--envs", "1"]
ARGS += ["--policy", "greedy", "--winner", "max-id"]
TIMING = {"et", "wall_s", "agent_steps_per_s"}


def numbers(result: dict) -> list[dict]:
    def strip(d: dict) -> dict:
        return {k: v for k, v in d.items() if k not in TIMING}

    return [
        {**strip(s), "per_instance": [strip(r) for r in s["per_instance"]]}
        for s in result["settings"]
    ]


def dpcn(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dpcn.cli", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


# The interrupted run: the CLI with every setting after the first delayed, so the signal
# sent on the first progress line always lands inside the second setting, however busy
# the machine (without it, a fast machine could finish all three first).
SLOW_AFTER_FIRST = """
import signal, sys, time
# A test run started in the background of a non-interactive shell inherits SIGINT as
# ignored; the CLI under test must see Ctrl-C as a user's terminal delivers it.
signal.signal(signal.SIGINT, signal.default_int_handler)
import dpcn.eval.runner as runner
from dpcn.cli import main
real, calls = runner.run_setting, []
def run_setting(*a, **kw):
    if calls:
        time.sleep(120)
    calls.append(1)
    return real(*a, **kw)
runner.run_setting = run_setting
sys.exit(main(sys.argv[1:]))
"""


def test_sigint_then_resume_equals_an_uninterrupted_run(tmp_path):
    part, full = tmp_path / "part.json", tmp_path / "full.json"
    p = subprocess.Popen(
        [sys.executable, "-c", SLOW_AFTER_FIRST, *ARGS, "--json", str(part)]
        + ["--csv", str(tmp_path / "part.csv")],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = []
    for line in p.stdout:  # not a terminal: one progress line per finished setting
        lines.append(line)
        if line.startswith("[1/3]"):
            p.send_signal(signal.SIGINT)
            break
    out, err = p.communicate(timeout=300)
    assert p.returncode == 130, "".join(lines) + out + err
    assert "--resume" in out
    partial = json.loads(part.read_text())
    assert partial["complete"] is False
    assert [s["setting"] for s in partial["settings"]] == ["16a_20x20_d00"]
    assert (tmp_path / "part.csv").read_text().count("\n") == 2  # header + one row

    r = dpcn(*ARGS, "--json", str(part), "--resume")
    out, err = r.communicate(timeout=300)
    assert r.returncode == 0, out + err
    assert "1 settings done, 2 to run" in out
    assert "[1/3]" not in out  # the finished setting was not run again

    u = dpcn(*ARGS, "--json", str(full))
    out, err = u.communicate(timeout=300)
    assert u.returncode == 0, out + err
    resumed, uninterrupted = json.loads(part.read_text()), json.loads(full.read_text())
    assert resumed["complete"] is True and uninterrupted["complete"] is True
    assert numbers(resumed) == numbers(uninterrupted)


def test_sigterm_saves_the_finished_settings_and_removes_the_lock(tmp_path):
    part = tmp_path / "part.json"
    p = subprocess.Popen(
        [sys.executable, "-c", SLOW_AFTER_FIRST, *ARGS, "--json", str(part)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = []
    for line in p.stdout:
        lines.append(line)
        if line.startswith("[1/3]"):
            p.send_signal(signal.SIGTERM)
            break
    out, err = p.communicate(timeout=300)
    text = " ".join(("".join(lines) + out).split())
    assert p.returncode == 130, text + err
    assert f"interrupted: 1 finished settings are in {part}" in text, text
    assert "rerun with --resume" in text
    assert json.loads(part.read_text())["complete"] is False
    assert not (tmp_path / "part.json.lock").exists()


def test_resume_refuses_other_options(tmp_path):
    part = tmp_path / "r.json"
    p = dpcn(*ARGS[:4], "1", *ARGS[5:], "--json", str(part))
    p.communicate(timeout=300)
    assert p.returncode == 0
    args = [a if a != "max-id" else "hr" for a in ARGS]
    r = dpcn(*args[:4], "1", *args[5:], "--json", str(part), "--resume")
    out, err = r.communicate(timeout=300)
    assert r.returncode == 2 and "winner='max-id'" in err, out + err


def one_setting_result(tmp_path):
    """A finished one-instance result: its path, its JSON and a copy of its config."""
    path = tmp_path / "r.json"
    p = dpcn(*ARGS[:4], "1", *ARGS[5:], "--json", str(path))
    p.communicate(timeout=300)
    assert p.returncode == 0
    result = json.loads(path.read_text())
    return path, result, dict(result["config"])


def test_resume_refuses_another_shield_and_reads_old_results_as_no_shield(tmp_path):
    from dpcn.commands.eval import EvalError, resume_records

    path, result, config = one_setting_result(tmp_path)
    assert (config["shield"], config["shield_ties"]) == ("none", "distance")
    # A result written before the shield keys existed was made without a shield.
    del result["config"]["shield"], result["config"]["shield_ties"]
    result["settings"] = []
    path.write_text(json.dumps(result))
    records, _ = resume_records(str(path), config, [])
    assert records == []  # accepted: the defaults stand in for the missing keys
    for key, value in (("shield", "pibt"), ("shield_ties", "pnse")):
        try:
            resume_records(str(path), {**config, key: value}, [])
        except EvalError as e:
            assert f"{key}={value!r}" in str(e)
        else:
            raise AssertionError(f"--resume accepted another {key}")


def test_resume_checks_the_lacam_budget_only_where_lacam_runs(tmp_path):
    from dpcn.commands.eval import EvalError, resume_records

    path, result, config = one_setting_result(tmp_path)
    assert (config["lacam_seconds"], config["lacam_refine"]) == (10.0, False)
    # written before the keys existed: LaCAM's defaults
    del result["config"]["lacam_seconds"], result["config"]["lacam_refine"]
    result["settings"] = []
    path.write_text(json.dumps(result))
    other = {**config, "lacam_seconds": 2.0}
    assert resume_records(str(path), other, [])[0] == []  # no LaCAM: the budget is moot
    for lacam in ({"policy": "lacam"}, {"shield": "lacam"}):
        path.write_text(json.dumps({**result, "config": {**result["config"], **lacam}}))
        assert resume_records(str(path), {**config, **lacam}, [])[0] == []
        for key, value in (("lacam_seconds", 2.0), ("lacam_refine", True)):
            try:
                resume_records(str(path), {**config, **lacam, key: value}, [])
            except EvalError as e:
                assert f"{key}={value!r}" in str(e)
            else:
                raise AssertionError(f"--resume accepted another {key} with {lacam}")


def test_resume_refuses_a_lacam_result_made_by_the_lacam_before_the_scatter(tmp_path):
    from dpcn.commands.eval import LACAM, EvalError, resume_records

    path, result, config = one_setting_result(tmp_path)
    assert config["lacam"] == LACAM
    del result["config"]["lacam"]  # written before the key: the LaCAM of then
    result["settings"] = []
    path.write_text(json.dumps(result))
    assert resume_records(str(path), config, [])[0] == []  # no LaCAM: the same result
    lacam = {"policy": "lacam"}
    path.write_text(json.dumps({**result, "config": {**result["config"], **lacam}}))
    with pytest.raises(EvalError, match="one PIBT run, a budget per search"):
        resume_records(str(path), {**config, **lacam}, [])


def test_resume_refuses_settings_run_under_another_step_limit(tmp_path):
    from dpcn.commands.eval import EvalError, resume_records
    from dpcn.eval.suites import get_suite, select_settings

    path, result, config = one_setting_result(tmp_path)
    quick = get_suite("quick")
    same = select_settings(quick, None, 1)
    assert len(resume_records(str(path), config, same)[0]) == len(result["settings"])
    longer = select_settings(quick, None, 1, max_steps=512)
    try:
        resume_records(str(path), config, longer)
    except EvalError as e:
        assert "T=256" in str(e)
    else:
        raise AssertionError("--resume accepted settings run under another --max-steps")

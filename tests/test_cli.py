"""The dpcn CLI: `dpcn rollout` equals the Rust `dpcn-rollout`, help texts, export."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dpcn._core import SUMMARY_FIELDS

ROOT = Path(__file__).resolve().parents[1]
# The summary keys (the eval names); the standard deviations and the lifelong means are
# summed in a different order (Python's fsum), so they agree to rounding only.
CLOSE = ("el_std", "tm_std", "throughput", "goals_per_agent")
SAME = [k for k in SUMMARY_FIELDS if k not in CLOSE]
CONFIGS = [
    "--map random:20x20:0.2 --agents 16 --envs 6 --episodes 14 --seed 3".split(),
    (
        "--map random-independent:25x25:0.3 --agents 24 --envs 4 --episodes 9 "
        "--winner random --mode train --seed 11 --max-steps 64"
    ).split(),
    "--map random:16x16:0.2 --agents 12 --envs 3 --episodes 5 --seed 5 --lifelong".split(),
]


@pytest.fixture(scope="session")
def rollout_bin() -> Path:
    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.skip("cargo not found")
    subprocess.run([cargo, "build", "--release", "-p", "dpcn-core"], cwd=ROOT, check=True)
    return ROOT / "target" / "release" / "dpcn-rollout"


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def dpcn(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "dpcn.cli", *args], capture_output=True, text=True, cwd=ROOT
    )


def rust(bin_: Path, *args: str) -> dict:
    r = subprocess.run([str(bin_), *args, "--json"], capture_output=True, text=True, check=True)
    return last_json(r.stdout)


@pytest.mark.parametrize("flags", CONFIGS, ids=["max-id-test", "random-train", "lifelong"])
@pytest.mark.parametrize("fused", [False, True], ids=["rounds", "fused"])
def test_rollout_equals_rust_binary(rollout_bin, flags, fused):
    want = rust(rollout_bin, *flags)
    # The core's own loop is the default; --rounds goes through Python every timestep.
    r = dpcn("rollout", *flags, "--json", *([] if fused else ["--rounds"]))
    assert r.returncode == 0, r.stderr
    got = last_json(r.stdout)
    assert list(got) == list(want)  # the same keys, in the same order
    assert set(SUMMARY_FIELDS) <= set(got)
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}
    for k in CLOSE:  # None on both sides when nothing was solved
        assert (got[k] is None) == (want[k] is None)
        if want[k] is not None:
            assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-12)
    assert got["collisions"] == 0 and got["agent_steps_per_s"] > 0


def test_rollout_on_map_file_equals_rust_binary(rollout_bin, tmp_path):
    export = "instances export --map random:16x16:0.25 --agents 4 --count 1 --seed 2 --out"
    r = dpcn(*export.split(), str(tmp_path))
    assert r.returncode == 0, r.stderr
    (m,) = tmp_path.glob("*.map")
    flags = ["--map", str(m), "--agents", "10", "--envs", "3", "--episodes", "7", "--argmax"]
    want = rust(rollout_bin, *flags)
    got = last_json(dpcn("rollout", *flags, "--json").stdout)
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}
    scen = m.with_suffix(".scen")
    flags = ["--map", str(m), "--scen", str(scen), "--agents", "4", "--envs", "2"]
    want = rust(rollout_bin, *flags)
    got = last_json(dpcn("rollout", *flags, "--json").stdout)
    assert {k: got[k] for k in SAME} == {k: want[k] for k in SAME}


def test_help_texts():
    exe = Path(sys.executable).parent / "dpcn"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "dpcn.cli"]
    r = subprocess.run([*cmd, "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "rollout" in r.stdout and "instances" in r.stdout
    r = subprocess.run([*cmd, "rollout", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    flags = "--map --scen --agents --envs --episodes --winner --mode --max-rounds --argmax"
    for flag in [*flags.split(), "--no-observe", "--rounds", "--json"]:
        assert flag in r.stdout
    r = dpcn("instances", "export", "--help")
    assert r.returncode == 0 and "--count" in r.stdout


def test_instances_export(tmp_path):
    args = "instances export --map random:12x14:0.2 --agents 5 --count 3 --seed 7 --out".split()
    args.append(str(tmp_path / "a"))
    assert dpcn(*args).returncode == 0
    assert dpcn(*args[:-1], str(tmp_path / "b")).returncode == 0
    maps = sorted((tmp_path / "a").glob("*.map"))
    assert len(maps) == 3 and len(list((tmp_path / "a").glob("*.scen"))) == 3
    for m in maps:  # a pure function of (spec, agents, seed, index)
        assert m.read_text() == (tmp_path / "b" / m.name).read_text()
        scen = m.with_suffix(".scen")
        assert scen.read_text() == (tmp_path / "b" / scen.name).read_text()
    index = json.loads((tmp_path / "a" / "index.json").read_text())
    assert [i["map"] for i in index["instances"]] == [m.name for m in maps]
    from dpcn import Instance

    inst = Instance.from_files(str(maps[1]), str(maps[1].with_suffix(".scen")))
    assert (inst.height, inst.width, inst.agents) == (12, 14, 5)


def test_errors_are_reported_not_raised(tmp_path):
    r = dpcn("rollout", "--map", str(tmp_path / "missing.map"))
    assert r.returncode == 2 and "missing.map" in r.stderr and "Traceback" not in r.stderr
    r = dpcn("rollout", "--fov", "4")
    assert r.returncode == 2 and "fov" in r.stderr


def test_one_error_handler_for_every_command(tmp_path):
    """cli.main turns user-facing errors of any command (core, evaluation, files) into one
    line on stderr and exit code 2, never a traceback."""
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    wrong = tmp_path / "wrong.json"
    wrong.write_text("{}")
    for args, needle in [
        (["plot", str(bad), "--out", str(tmp_path)], "not JSON"),
        (["plot", str(wrong), "--out", str(tmp_path)], "not a dpcn eval result"),
        (["eval", "--suite", "quick", "--settings", "no-such-setting", "--quiet"], "no-such"),
    ]:
        r = dpcn(*args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert "error:" in r.stderr and needle in r.stderr and "Traceback" not in r.stderr


def test_train_flags_come_from_the_dataclasses(tmp_path):
    """`dpcn train STAGE` flags are the fields of PPOArgs / ReinforceArgs (tyro), the shared
    ones declared once on TrainArgs; --config FILE.json fills fields, flags given win."""
    from dataclasses import fields

    from dpcn.train.config import PPOArgs, ReinforceArgs, TrainArgs, from_cli

    for stage, cls in (("intention", PPOArgs), ("pnse", ReinforceArgs)):
        r = dpcn("train", stage, "--help")
        assert r.returncode == 0, r.stderr
        for f in fields(cls):
            assert "--" + f.name.replace("_", "-") in r.stdout, (stage, f.name)
        assert "--config" in r.stdout and "--no-blocking" in r.stdout
    shared = {f.name for f in fields(TrainArgs)}
    assert shared <= {f.name for f in fields(PPOArgs)} & {f.name for f in fields(ReinforceArgs)}
    assert PPOArgs().out != ReinforceArgs().out  # each stage keeps its own defaults
    cfg = tmp_path / "args.json"
    cfg.write_text('{"seed": 4, "envs": 2, "imitation_drive": "mixed"}')
    a = from_cli(PPOArgs, ["--envs", "3", "--config", str(cfg), "--no-blocking"], "p", "")
    assert (a.seed, a.envs, a.imitation_drive, a.blocking) == (4, 3, "mixed", False)
    cfg.write_text('{"sed": 4}')
    for args, needle in [
        (["--config", str(cfg)], "unknown fields ['sed']"),
        (["--dagger-share", "3", "--out", str(tmp_path / "x")], "--dagger-share"),
    ]:
        r = dpcn("train", "intention", *args)
        assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = dpcn("train", "intention", "--imitation-drive", "polciy")
    assert r.returncode == 2 and "polciy" in r.stdout + r.stderr
    r = dpcn("rollout", "--no-such-flag")
    assert r.returncode == 2 and "unrecognized arguments: --no-such-flag" in r.stderr

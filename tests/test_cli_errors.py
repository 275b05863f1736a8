"""Every `dpcn` command on bad input: negative, huge and non-finite numbers, missing
files, directories where files belong, non-UTF-8 and deeply nested files. Each must end
in one line `dpcn CMD: error: ...` (exit code 2, argparse's own for bad flag values),
never a traceback and never the CLI's "internal error" (a bug)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dpcn import _core
from dpcn.cli import main

ROOT = Path(__file__).resolve().parents[1]
ROLLOUT_BIN = ROOT / "target" / "release" / "dpcn-rollout"
HUGE = "9" * 30


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    inst = _core.Instance.random(8, 8, 0.1, 4, seed=0, index=0)
    inst.write(str(d / "ok.map"), str(d / "ok-random-1.scen"))
    (d / "latin1.map").write_bytes(b"type octile\nheight 1\nwidth 2\nmap\n.\xe9\n")
    (d / "latin1.scen").write_bytes(b"version 1\n0\tok.map\t8\t8\t0\t0\t1\t1\t2\xe9\n")
    (d / "latin1.txt").write_bytes(b"agents=1\nsolution=\n0:(0,0),\xff\n")
    (d / "latin1.json").write_bytes(b'{"a": "\xe9"}')
    (d / "deep.json").write_text("[" * 50_000 + "]" * 50_000)
    (d / "garbage.pt").write_bytes(bytes(range(256)) * 4)
    (d / "adir").mkdir()
    return d


def cli(argv: list[str], capsys) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse refusing a flag's value
        rc = e.code
    out = capsys.readouterr()
    return rc, out.out + out.err


F = "{d}"  # replaced by the fixture's directory
CASES = [
    # dpcn rollout: counts, seeds and numbers past what the core takes
    ("rollout --agents -1", "argument --agents: expected an integer in 1.."),
    (f"rollout --agents {HUGE}", "argument --agents: expected an integer"),
    ("rollout --envs 0", "argument --envs"),
    ("rollout --seed -1", "argument --seed: expected an integer in 0..18446744073709551615"),
    ("rollout --seed 18446744073709551616", "argument --seed"),
    ("rollout --fov 4294967297", "fov = 4294967297: at most 63"),
    ("rollout --fov 18446744073709551616", "argument --fov"),
    ("rollout --fov 4", "fov"),
    ("rollout --max-steps -5", "argument --max-steps"),
    ("rollout --eps nan", "argument --eps: expected a finite number"),
    ("rollout --threads -1", "argument --threads"),
    ("rollout --episodes 0", "argument --episodes"),
    ("rollout --agents 1x", "argument --agents: expected an integer, got '1x'"),
    ("rollout --map {d}/missing.map", "missing.map"),
    ("rollout --map {d}/latin1.map", "latin1.map"),
    ("rollout --map random:0x0:0.1", "map size = 0x0"),
    # dpcn solve
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --seed -1", "--seed"),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --step-s -1", "--step-s"),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --step-s nan", "--step-s"),
    (
        "solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --lacam-seconds nan",
        "argument --lacam-seconds: expected a finite number >= 0, got nan",
    ),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --lacam-seconds -1", "-1"),
    # budgets that bind: none at all, too many PIBT runs, an endless lifelong run
    (
        "solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --planner lacam "
        "--lacam-refine --lacam-seconds 0 --lacam-nodes 0",
        "no budget at all",
    ),
    (
        "solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --planner lacam "
        "--lacam-pibt-runs 1000000",
        "lacam-pibt-runs = 1000000: at most 1000",
    ),
    (
        "solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --lifelong "
        "--horizon 10000000 --planner expert",
        "argument --horizon: expected an integer in 1..100000",
    ),
    (f"solve --map {{d}}/ok.map --scen {{d}}/ok-random-1.scen --agents {HUGE}", "--agents"),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 0", "--agents"),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --max-steps 0", "max-steps"),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --out {d}/adir", "adir"),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --json {d}/adir", "adir"),
    ("solve --map {d}/missing.map --scen {d}/ok-random-1.scen --agents 2", "missing.map"),
    ("solve --map {d}/latin1.map --scen {d}/ok-random-1.scen --agents 2", "latin1.map"),
    ("solve --map {d}/ok.map --scen {d}/latin1.scen --agents 1", "latin1.scen"),
    ("solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --pnse {d}/x.pt", "x.pt"),
    (
        "solve --map {d}/ok.map --scen {d}/ok-random-1.scen --agents 2 --planner "
        "checkpoint:{d}/garbage.pt --winner max-id --engine torch",
        "garbage.pt",
    ),
    # dpcn validate
    ("validate --map {d}/ok.map --scen {d}/ok-random-1.scen --agents -1 {d}/x.txt", "--agents"),
    ("validate --map {d}/ok.map --scen {d}/ok-random-1.scen {d}/missing.txt", "missing.txt"),
    ("validate --map {d}/ok.map --scen {d}/ok-random-1.scen {d}/latin1.txt", "not UTF-8"),
    ("validate --map {d}/ok.map --scen {d}/ok-random-1.scen {d}/adir", "adir"),
    ("validate --map {d}/latin1.map --scen {d}/ok-random-1.scen {d}/latin1.txt", "latin1"),
    # dpcn eval
    ("eval --instances -1", "argument --instances"),
    ("eval --seed -1", "argument --seed"),
    ("eval --envs 0", "argument --envs"),
    ("eval --lacam-seconds inf", "argument --lacam-seconds"),
    ("eval --threads -2", "argument --threads"),
    ("eval --max-steps 0", "argument --max-steps"),
    ("eval --settings nope --policy greedy", "nope"),
    ("eval --policy greedy --instances 1 --json {d}/adir", "adir"),
    ("eval --policy greedy --instances 1 --csv {d}/adir", "adir"),
    ("eval --policy greedy --instances 1 --json {d}/deep.json --resume", "nested"),
    ("eval --policy greedy --instances 1 --json {d}/latin1.json --resume", "not UTF-8"),
    ("eval --map {d}/latin1.map --scen {d}/ok-random-1.scen --agents 2", "latin1.map"),
    ("eval --map {d}/ok.map --scen {d}/ok-random-1.scen --agents -5", "-5"),
    (f"eval --map {{d}}/ok.map --scen {{d}}/ok-random-1.scen --agents {HUGE}", HUGE[:10]),
    ("eval --suite benchmark --maps {d}/nodir --instances 1 --policy greedy", "nodir"),
    ("eval --policy checkpoint:{d}/garbage.pt --winner max-id --engine torch", "garbage.pt"),
    # the others
    ("instances export --count -1 --out {d}/inst", "argument --count"),
    ("instances export --seed -1 --out {d}/inst", "argument --seed"),
    ("instances export --map {d}/latin1.map --out {d}/inst", "latin1.map"),
    ("export-weights {d}/missing.pt {d}/out.safetensors", "missing.pt"),
    ("export-weights {d}/garbage.pt {d}/out.safetensors", "garbage.pt"),
    ("plot {d}/deep.json --out {d}/plots", "nested"),
    ("plot {d}/latin1.json --out {d}/plots", "not UTF-8"),
    ("plot {d}/missing.json --out {d}/plots", "missing.json"),
    ("bench env --envs -1", "argument --envs"),
    ("bench env --repeats 0", "argument --repeats"),
    ("train intention --config {d}/latin1.json", "latin1.json"),
    ("train intention --config {d}/deep.json", "nested"),
    ("train intention --config {d}/missing.json", "missing.json"),
    ("train intention --device nosuch --out {d}/run", "--device 'nosuch'"),
    ("train intention --device cuda:99 --out {d}/run", "--device cuda:99"),
    ("train curve {d}/nodir --instances -1", "argument --instances"),
    ("train curve {d}/nodir", "nodir"),
]


@pytest.mark.parametrize("argv,expect", CASES, ids=[c[0][:60] for c in CASES])
def test_bad_input_is_one_clear_error(files, capsys, argv, expect):
    command = argv.split()[0]
    t0 = time.perf_counter()
    rc, out = cli(argv.replace(F, str(files)).split(), capsys)
    text = " ".join(out.split())
    assert rc == 2, text
    assert f"dpcn {command}" in text and "error" in text, text
    assert "Traceback" not in text and "internal error" not in text, text
    assert expect.replace(F, str(files)) in text, text
    # Outputs are checked before the work, not after it.
    assert time.perf_counter() - t0 < 60


def test_distance_fields_past_memory_are_refused_before_they_are_allocated(tmp_path):
    """10,000 agents on a 1912 x 1800 map used to abort (exit 134, a Rust backtrace:
    "memory allocation of 137664000000 bytes failed"). Past the budget the fields are
    lazy now; a budget below even what lazy fields need (10 MB here: the map's per-cell
    tables alone are 182 MB) is one line naming the memory, the limit and the flag."""
    h, w, n = 1912, 1800, 10_000
    m, sc = tmp_path / "big.map", tmp_path / "big.scen"
    m.write_text(f"type octile\nheight {h}\nwidth {w}\nmap\n" + ("." * w + "\n") * h)
    rows = [
        f"{i // 10}\tbig.map\t{w}\t{h}\t{i % w}\t{i // w}\t{i % w}\t{h - 1 - i // w}\t0"
        for i in range(n)
    ]
    sc.write_text("version 1\n" + "\n".join(rows) + "\n")
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "solve", "--map", str(m), "--scen", str(sc)]
        + ["--agents", str(n), "--planner", "expert", "--dist-memory", "0.01"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2, r.stderr[-2000:]
    err = " ".join(r.stderr.split())
    assert "10000 agents" in err and "172.1 GB of dense distance fields" in err, err
    assert "0.010 GB" in err and "--dist-memory" in err, err
    assert "Traceback" not in r.stderr and "memory allocation" not in r.stderr


def test_an_unexpected_exception_is_one_line_naming_a_bug(capsys, monkeypatch):
    from dpcn.cli import run_command

    def boom(args):
        raise TypeError("a bug")

    rc = run_command("plot", boom, None)
    err = capsys.readouterr().err
    assert rc == 3 and "dpcn plot: error: internal error (TypeError: a bug)" in err
    assert "Traceback" not in err
    monkeypatch.setenv("DPCN_TRACEBACK", "1")
    run_command("plot", boom, None)
    assert "Traceback" in capsys.readouterr().err


@pytest.mark.skipif(
    not ROLLOUT_BIN.is_file(), reason="target/release/dpcn-rollout not built (cargo build)"
)
@pytest.mark.parametrize("value", ["nan", "-1", "inf"])
def test_dpcn_rollout_refuses_a_non_finite_lacam_budget(value):
    r = subprocess.run(
        [str(ROLLOUT_BIN), "--policy", "lacam", f"--lacam-seconds={value}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--lacam-seconds" in r.stderr, r.stderr
    assert "finite number >= 0" in r.stderr and "max_seconds" not in r.stderr, r.stderr


@pytest.mark.skipif(
    not ROLLOUT_BIN.is_file(), reason="target/release/dpcn-rollout not built (cargo build)"
)
@pytest.mark.parametrize("flag", ["--threads", "--agents", "--lacam-pibt-runs"])
def test_dpcn_rollout_refuses_a_negative_count_as_a_bad_value(flag):
    r = subprocess.run([str(ROLLOUT_BIN), flag, "-1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert f"invalid value '-1' for '{flag}" in r.stderr, r.stderr
    assert "unexpected argument" not in r.stderr


@pytest.mark.skipif(
    not ROLLOUT_BIN.is_file(), reason="target/release/dpcn-rollout not built (cargo build)"
)
def test_dpcn_rollout_refuses_too_many_pibt_runs():
    r = subprocess.run(
        [str(ROLLOUT_BIN), "--policy", "lacam", "--lacam-pibt-runs", "1000000"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "lacam-pibt-runs = 1000000: at most 1000" in r.stderr, r.stderr


def test_seconds_parser_values():
    from dpcn import argtypes

    assert argtypes.seconds("0") == 0.0 and argtypes.seconds("2.5") == 2.5
    for bad in ("nan", "inf", "-1", "x"):
        with pytest.raises(Exception, match="expected"):
            argtypes.seconds(bad)
    assert math.isfinite(argtypes.finite_float(0.0, strict=True)("1e-9"))
    json.dumps(argtypes.seed("18446744073709551615"))


def test_a_missing_file_is_named_without_python_s_errno(capsys):
    from dpcn.cli import main

    for cmd in (
        ["solve", "--map", "no-such.map", "--scen", "no-such.scen", "--agents", "2"],
        ["validate", "--map", "no-such.map", "--scen", "no-such.scen", "plan.txt"],
    ):
        assert main(cmd) == 2
        err = capsys.readouterr().err
        assert "no-such.map: no such file or directory" in err and "Errno" not in err, err

"""Bad inputs, one table: each must raise a named error (or warn) and never abort the
process. Every case runs in a fresh subprocess, so an abort (a failed allocation, a
Rust panic past the boundary) fails its case instead of the whole session."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAP = "type octile\nheight 3\nwidth 4\nmap\n....\n....\n....\n"
SCEN = "version 1\n0\tother.map\t4\t3\t0\t0\t3\t2\t5\n"

# Files written into the case's directory before it runs: name -> bytes.
FILES = {
    "ok.map": MAP.encode(),
    "huge_h.map": b"type octile\nheight 4294967295\nwidth 4\nmap\n....\n",
    "tall.map": b"type octile\nheight 1000000\nwidth 4\nmap\n....\n",
    "wide.map": b"type octile\nheight 1\nwidth 1000000\nmap\n....\n",
    "square.map": b"type octile\nheight 1000000\nwidth 1000000\nmap\n....\n",
    "bom.map": b"\xef\xbb\xbf" + MAP.encode(),
    "latin1.map": b"type octile\nheight 1\nwidth 2\nmap\n.\xe9\n",
    "empty.map": b"",
    "badchar.map": b"type octile\nheight 1\nwidth 2\nmap\n.x\n",
    "other.scen": SCEN.encode(),
    "garbage.pt": bytes(range(256)) * 4,
    "truncated.pt": b"PK\x03\x04" + b"\x00" * 20,
}

# (id, code run with `from dpcn import *` and `import numpy as np` done, expected
# exception class name or "warning:<Class>" or "ok").
CASES = [
    ("map-height-2^32", "read_map('huge_h.map')", "MapFormatError"),
    ("map-height-1e6", "read_map('tall.map')", "MapFormatError"),
    ("map-width-1e6", "read_map('wide.map')", "MapFormatError"),
    ("map-1e6-square", "read_map('square.map')", "MapFormatError"),
    ("map-bom", "read_map('bom.map')", "MapFormatError"),
    ("map-invalid-utf8", "read_map('latin1.map')", "MapFormatError"),
    ("map-empty", "read_map('empty.map')", "MapFormatError"),
    ("map-bad-char", "read_map('badchar.map')", "MapFormatError"),
    ("map-missing", "read_map('nope.map')", "FileNotFoundError"),
    ("env-huge-map", "DPCNEnv(EnvConfig(map='huge_h.map', agents=2, envs=1))", "MapFormatError"),
    (
        "instance-huge-map",
        "Instance.from_files('tall.map', 'other.scen', 1)",
        "MapFormatError",
    ),
    ("scen-other-map", "Instance.from_files('ok.map', 'other.scen', 1)", "warning:UserWarning"),
    ("fov-2^32+1", "DPCNEnv(EnvConfig(fov=4294967297))", "ConfigError"),
    ("fov-100001", "DPCNEnv(EnvConfig(fov=100001))", "ConfigError"),
    ("fov-2^63+1", "DPCNEnv(EnvConfig(fov=9223372036854775809))", "ConfigError"),
    ("fov-even", "DPCNEnv(EnvConfig(fov=4))", "ConfigError"),
    ("envs-1e9", "DPCNEnv(EnvConfig(envs=1000000000))", "ConfigError"),
    ("agents-x-envs", "DPCNEnv(EnvConfig(agents=1 << 19, envs=4))", "ConfigError"),
    ("random-20000^2", "DPCNEnv(EnvConfig(map='random:20000x20000:0.1'))", "ConfigError"),
    (
        "step-before-intend",
        "e = DPCNEnv(EnvConfig(agents=4, envs=2)); e.reset(); e.step()",
        "CallOrderError",
    ),
    (
        "conflict-sets-before-intend",
        "e = DPCNEnv(EnvConfig(agents=4, envs=2)); e.reset(); e.conflict_sets()",
        "CallOrderError",
    ),
    (
        "step-twice",
        "e = DPCNEnv(EnvConfig(agents=4, envs=2)); e.reset(); e.intend(e.greedy_probs());"
        " e.negotiate(); e.step(); e.step()",
        "CallOrderError",
    ),
    (
        "probs-nan",
        "e = DPCNEnv(EnvConfig()); e.reset(); e.intend(np.full_like(e.probs, np.nan))",
        "ShapeError",
    ),
    (
        "probs-sum-overflow",
        "e = DPCNEnv(EnvConfig()); e.reset(); e.intend(np.full_like(e.probs, 3e38))",
        "ShapeError",
    ),
    (
        "probs-wrong-dtype",
        "e = DPCNEnv(EnvConfig()); e.reset(); e.intend(e.probs.astype('f8'))",
        "TypeError",
    ),
]

# A 1000x1000 map with an endless (10**15) or default episode count: instances are drawn
# lazily, so this returns at once (it used to build every instance up front).
FILES["big.map"] = b"type octile\nheight 1000\nwidth 1000\nmap\n" + (b"." * 1000 + b"\n") * 1000
CASES.append(("lazy-map-instances", "Source.from_map('big.map', 4, 10**15, 0)", "ok"))
CASES.append(("lazy-map-env", "DPCNEnv(EnvConfig(map='big.map', agents=4, envs=2))", "ok"))

# Winner rules handed to env.negotiate: each result must be refused.
for _name, _rule in [
    ("scalar", "lambda s: 0"),
    ("length-1", "lambda s: np.zeros(1, np.int32)"),
    ("float", "lambda s: np.full(s.n, 1.9)"),
    ("int64-wrap", "lambda s: np.full(s.n, 2**40, np.int64)"),
    ("none", "lambda s: None"),
    ("out-of-range", "lambda s: np.full(s.n, 4, np.int32)"),
]:
    CASES.append(
        (
            f"negotiate-{_name}",
            "e = DPCNEnv(EnvConfig(map='random:6x6:0.0', agents=20, envs=2, seed=1)); e.reset();"
            f" e.intend(e.greedy_probs()); e.negotiate({_rule})",
            "ShapeError",
        )
    )

DRIVER = """
import os, sys, warnings, traceback
os.chdir(sys.argv[1])
warnings.simplefilter("error")
import numpy as np
from dpcn import *
try:
    exec(sys.argv[2])
except Warning as w:
    print("RESULT warning:" + type(w).__name__, w)
except BaseException as e:
    print("RESULT " + type(e).__name__, e)
else:
    print("RESULT ok")
"""


def run_case(tmp_path: Path, code: str) -> subprocess.CompletedProcess:
    for name, data in FILES.items():
        (tmp_path / name).write_bytes(data)
    return subprocess.run(
        [sys.executable, "-c", DRIVER, str(tmp_path), code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


@pytest.mark.parametrize("code,expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_a_named_error(tmp_path, code, expected):
    r = run_case(tmp_path, code)
    assert r.returncode == 0, f"process died ({r.returncode}): {r.stderr[-2000:]}"
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    got = line.split()[1]
    assert got == expected, line
    assert "internal error" not in line and "panic" not in line.lower(), line


# --- checkpoints -------------------------------------------------------------------------

PWNED = "pwned.txt"


class _Exploit:
    """Unpickling this calls os.system: what a crafted .pt could do to a weights_only=False
    loader."""

    def __reduce__(self):
        import os

        return (os.system, (f"touch {PWNED}",))


def _crafted_checkpoints(tmp_path: Path) -> dict[str, Path]:
    import torch

    from dpcn.nets import intention, pnse

    out = {}
    p = tmp_path / "exploit.pt"
    with open(p, "wb") as f:
        pickle.dump({"format": intention.CHECKPOINT_FORMAT, "x": _Exploit()}, f)
    out["exploit-pickle"] = p
    p = tmp_path / "exploit-zip.pt"
    torch.save({"format": intention.CHECKPOINT_FORMAT, "x": _Exploit()}, p)
    out["exploit-torch"] = p
    for name in ("garbage.pt", "truncated.pt"):
        (tmp_path / name).write_bytes(FILES[name])
        out[name] = tmp_path / name
    shipped = ROOT / "python" / "dpcn" / "checkpoints"
    data = (shipped / "intention_small.pt").read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    out["cut-in-half"] = tmp_path / "cut.pt"
    torch.save({"format": intention.CHECKPOINT_FORMAT, "state_dict": {}}, tmp_path / "nokey.pt")
    out["missing-key"] = tmp_path / "nokey.pt"
    torch.save(
        {
            "format": intention.CHECKPOINT_FORMAT,
            "net_config": "big",
            "state_dict": {},
            "step": 0,
            "extra": {},
        },
        tmp_path / "kind.pt",
    )
    out["wrong-type"] = tmp_path / "kind.pt"
    out["pnse-as-intention"] = shipped / "pnse.pt"
    assert pnse.CHECKPOINT_FORMAT  # both kinds exist
    return out


def test_checkpoints_never_run_code_and_fail_clearly(tmp_path, monkeypatch):
    from dpcn.nets.checkpoint import CheckpointError
    from dpcn.nets.intention import load_checkpoint
    from dpcn.nets.pnse import load_checkpoint as load_pnse

    monkeypatch.chdir(tmp_path)
    cases = _crafted_checkpoints(tmp_path)
    for name, path in cases.items():
        with pytest.raises(CheckpointError, match=str(path.name)):
            load_checkpoint(path)
        assert not (tmp_path / PWNED).exists(), f"{name}: the crafted pickle ran code"
    with pytest.raises(CheckpointError, match="is not a PNSE checkpoint"):
        load_pnse(ROOT / "python" / "dpcn" / "checkpoints" / "intention_small.pt")


def test_cli_reports_a_bad_checkpoint(tmp_path):
    (tmp_path / "bad.pt").write_bytes(FILES["garbage.pt"])
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "dpcn.cli",
            "eval",
            "--suite",
            "quick",
            "--instances",
            "1",
            "--policy",
            f"checkpoint:{tmp_path / 'bad.pt'}",
            "--winner",
            "max-id",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "bad.pt" in r.stdout + r.stderr and "Traceback" not in r.stderr


def test_eval_checks_output_paths_before_running(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "dpcn.cli",
            "eval",
            "--suite",
            "quick",
            "--instances",
            "1",
            "--policy",
            "greedy",
            "--winner",
            "max-id",
            "--json",
            str(tmp_path),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert r.returncode == 2 and "directory" in r.stderr, r.stdout + r.stderr
    assert "16a_20x20" not in r.stdout  # failed before the first setting ran


ROLLOUT_CASES = [
    ("fov-2^32+1", ["--fov", "4294967297"], "at most 63"),
    ("fov-2^63+1", ["--fov", "9223372036854775809"], "at most 63"),
    ("envs-1e9", ["--envs", "1000000000"], "at most 65536"),
    ("huge-map", ["--map", "huge_h.map"], "too large"),
    ("random-20000^2", ["--map", "random:20000x20000:0.1"], "at most 4194304 cells"),
    # a bad value names the flag and the value, at both entry points
    ("winner-bogus", ["--winner", "bogus"], "--winner"),
    ("agents-abc", ["--agents", "abc"], "'abc'"),
]


@pytest.mark.parametrize(
    "args,message", [c[1:] for c in ROLLOUT_CASES], ids=[c[0] for c in ROLLOUT_CASES]
)
@pytest.mark.parametrize("entry", ["dpcn rollout", "dpcn-rollout"])
def test_rollout_entry_points_refuse_absurd_sizes(tmp_path, entry, args, message):
    (tmp_path / "huge_h.map").write_bytes(FILES["huge_h.map"])
    if entry == "dpcn-rollout":
        exe = ROOT / "target" / "release" / "dpcn-rollout"
        if not exe.is_file():
            pytest.skip("dpcn-rollout not built (cargo build --release -p dpcn-core)")
        cmd = [str(exe), *args]
    else:
        cmd = [sys.executable, "-m", "dpcn.cli", "rollout", *args]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 2, f"{r.returncode}: {r.stderr[-2000:]}"
    assert message in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_no_sequence_of_public_calls_reaches_a_panic():
    """Random sequences of the env's public calls: each is fine or a named error, never
    the "internal error (Rust panic)" a panic becomes at the boundary."""
    import random

    import numpy as np

    from dpcn import DPCNEnv, DpcnError, EnvConfig

    def calls(env):
        p = np.full_like(env.probs, 0.2)
        return [
            env.reset,
            lambda: env._world.observe(env.obs, env.vec),
            env.greedy_probs,
            env.expert_probs,
            lambda: env.intend(p),
            env.conflict_sets,
            lambda: env.resolve(np.zeros(0, np.int32)),
            env.negotiate,
            env.step,
            lambda: env.step_fused(p, "max-id", True),
            env.positions,
            env.goals,
            env.intentions,
            env.take_episodes,
        ]

    for trial in range(150):
        rng = random.Random(trial)
        episodes = rng.choice([None, 1, 3])
        env = DPCNEnv(EnvConfig(map="random:6x6:0.2", agents=6, envs=2, episodes=episodes))
        options = calls(env)
        for _ in range(12):
            try:
                rng.choice(options)()
            except DpcnError as e:
                assert "internal error" not in str(e), f"trial {trial}: {e}"

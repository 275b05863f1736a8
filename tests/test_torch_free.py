"""The planner without torch: eval, solve (every shield), validate and rollout run with
torch made unimportable, and the commands that need torch name the extra to install
instead of a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from dpcn import _core

#: Run in a fresh interpreter: a meta-path finder refuses torch (as a bare install lacks
#: it), then the CLI runs argv; at the end torch must not have been imported.
RUNNER = textwrap.dedent(
    """
    import importlib.abc, json, sys

    class NoTorch(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "torch" or name.startswith("torch."):
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, NoTorch())
    from dpcn import cli

    code = cli.main(json.loads(sys.argv[1]))
    assert "torch" not in sys.modules
    sys.exit(code)
    """
)

MAP = (
    "type octile\nheight 6\nwidth 8\nmap\n"
    + "\n".join(["........", "..@@....", "........", "....@...", "........", "........"])
    + "\n"
)
SCEN_ROWS = [((0, 0), (7, 5)), ((7, 0), (0, 5)), ((0, 5), (7, 0)), ((7, 5), (0, 0))]


def no_torch(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", RUNNER, json.dumps(list(argv))],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


@pytest.fixture
def instance(tmp_path: Path) -> tuple[Path, Path]:
    m, s = tmp_path / "small.map", tmp_path / "small-random-1.scen"
    m.write_text(MAP)
    rows = ["version 1"] + [
        f"0\tsmall.map\t8\t6\t{sx}\t{sy}\t{gx}\t{gy}\t10" for (sx, sy), (gx, gy) in SCEN_ROWS
    ]
    s.write_text("\n".join(rows) + "\n")
    return m, s


def test_the_blocker_blocks_torch(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER.replace("from dpcn import cli", "import torch"), "[]"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode != 0 and "No module named 'torch'" in proc.stderr


def test_eval_quick_runs_without_torch(tmp_path):
    out = tmp_path / "quick.json"
    proc = no_torch(
        "eval", "--suite", "quick", "--instances", "2", "--quiet", "--json", str(out), cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    settings = json.loads(out.read_text())["settings"]
    assert len(settings) == 3 and all(len(s["per_instance"]) == 2 for s in settings)


@pytest.mark.parametrize("shield", _core.SHIELDS)
def test_solve_with_each_shield_and_validate_without_torch(tmp_path, instance, shield):
    m, s = instance
    plan = tmp_path / f"plan-{shield}.txt"
    base = ["--map", str(m), "--scen", str(s), "--agents", "4"]
    proc = no_torch("solve", *base, "--shield", shield, "--out", str(plan), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    proc = no_torch("validate", *base, str(plan), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "valid" in proc.stdout


def test_rollout_runs_without_torch(tmp_path):
    argv = ["rollout", "--map", "random:12x12:0.1", "--agents", "4", "--envs", "2"]
    proc = no_torch(*argv, "--episodes", "2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "intention", "--out", "runs/x", "--time-limit-min", "0.01"],
        ["export-weights", "in.pt", "out.safetensors"],
    ],
    ids=["train", "export-weights"],
)
def test_what_needs_torch_names_the_extra(tmp_path, argv):
    (tmp_path / "in.pt").write_bytes(b"not read")
    proc = no_torch(*argv, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith(f"dpcn {argv[0]}: error: this needs PyTorch")
    assert "pip install 'dpcn[train]'" in line and "Traceback" not in proc.stderr


def test_the_torch_engine_names_the_extra(tmp_path, instance):
    m, s = instance
    argv = ["solve", "--map", str(m), "--scen", str(s), "--agents", "4", "--engine", "torch"]
    proc = no_torch(*argv, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "pip install 'dpcn[train]'" in proc.stderr and "Traceback" not in proc.stderr

"""`dpcn train`: Ctrl-C finishes the iteration, saves final.pt atomically and prints how
to go on with --resume (a second Ctrl-C stops at once); a checkpoint that cannot be
written (file-size limit, full disk) is one clear error, not torch's RuntimeError."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from dpcn.cli import main
from dpcn.train import common

pytestmark = pytest.mark.slow  # end-to-end: real processes, seconds each


ROOT = Path(__file__).resolve().parents[1]
STEPS = 3 * 2 * 16  # agent-steps of one iteration below


def flags(out, iterations):
    return [
        "train",
        "intention",
        "--map",
        "random:10x10:0.1",
        "--agents",
        "3",
        "--envs",
        "2",
        "--rollout-steps",
        "16",
        "--total-agent-steps",
        str(STEPS * iterations),
        "--checkpoint-every",
        "0",
        "--seed",
        "5",
        "--out",
        str(out),
    ]


def interrupt_on_row(monkeypatch, row: int, times: int = 1, sig=signal.SIGINT):
    """Send SIGINT (or `sig`) to ourselves when metrics row `row` is written (a
    deterministic point inside the training loop, as a user's Ctrl-C between
    iterations)."""
    real, seen = common.MetricsLog.write, []

    def write(self, r):
        real(self, r)
        seen.append(1)
        if len(seen) == row:
            for _ in range(times):
                os.kill(os.getpid(), sig)

    monkeypatch.setattr(common.MetricsLog, "write", write)


def test_sigint_saves_a_final_checkpoint_and_says_how_to_resume(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    argv = flags(out, 10)
    monkeypatch.setattr(sys, "argv", ["dpcn", *argv])
    interrupt_on_row(monkeypatch, 2)
    assert main(argv) == 130
    text = capsys.readouterr()
    assert "finishing this iteration, then saving a final checkpoint" in text.err
    final = out / "final.pt"
    ck = torch.load(final, weights_only=True)
    assert ck["extra"]["iteration"] == 2 and ck["step"] == 2 * STEPS
    hint = " ".join(text.out.split())
    assert f"interrupted: saved {final}; continue the run with" in hint, hint
    assert f"--resume {final}" in hint and "--rollout-steps 16" in hint
    assert not list(out.glob(".*.tmp"))  # the atomic write left no temporary file
    # The printed command goes on from iteration 3 and finishes the run.
    monkeypatch.undo()
    resume = hint.split("continue the run with ")[1].split()
    assert resume[:3] == ["dpcn", "train", "intention"]
    assert main(resume[1:]) == 0
    assert torch.load(final, weights_only=True)["extra"]["iteration"] == 10
    rows = (out / "metrics.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, 11))


def test_sigterm_saves_a_final_checkpoint_as_sigint_does(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    before = signal.getsignal(signal.SIGTERM)
    interrupt_on_row(monkeypatch, 2, sig=signal.SIGTERM)
    assert main(flags(out, 10)) == 130
    text = capsys.readouterr()
    assert "finishing this iteration, then saving a final checkpoint" in text.err
    ck = torch.load(out / "final.pt", weights_only=True)
    assert ck["extra"]["iteration"] == 2 and ck["step"] == 2 * STEPS
    assert "continue the run with" in " ".join(text.out.split())
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_second_sigint_stops_at_once(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    interrupt_on_row(monkeypatch, 1, times=2)
    assert main(flags(out, 10)) == 130
    assert "dpcn train: interrupted" in capsys.readouterr().err
    assert not (out / "final.pt").exists()
    # The handler is gone again: a later SIGINT is Python's KeyboardInterrupt.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not common.stop_requested()


def limit_file_size():
    # Above the network's own weights (the native student writes them, 0.8 MB), below a
    # checkpoint with the optimizer's state (2.4 MB).
    resource.setrlimit(resource.RLIMIT_FSIZE, (1_200_000, 1_200_000))


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="no RLIMIT_FSIZE here")
def test_a_checkpoint_past_the_file_size_limit_is_a_clear_error(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", *flags(out, 1)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=limit_file_size,
    )
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert "dpcn train: error:" in r.stderr and "cannot write the checkpoint" in r.stderr
    assert "file-size limit" in r.stderr and "final.pt" in r.stderr, r.stderr
    assert not (out / "final.pt").exists()
    assert not list(out.glob(".*.tmp"))


def test_sigint_in_pnse_training_saves_its_final_checkpoint(tmp_path, capsys, monkeypatch):
    out = tmp_path / "pnse"
    argv = ["train", "pnse", "--map", "random:10x10:0.1", "--agents", "4", "--envs", "2"]
    argv += ["--total-updates", "20", "--checkpoint-every", "0", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", ["dpcn", *argv])
    interrupt_on_row(monkeypatch, 2)
    assert main(argv) == 130
    ck = torch.load(out / "final.pt", weights_only=True)
    assert ck["step"] == 2
    hint = " ".join(capsys.readouterr().out.split())
    assert f"--resume {out / 'final.pt'}" in hint and "dpcn train pnse" in hint, hint

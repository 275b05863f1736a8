"""Both training stages under torchrun with 2 CPU processes (gloo): each rank collects
from its own envs, DDP averages the gradients, rank 0 logs and checkpoints, and the run
fails if the ranks' weights ever differ at the end (`check_same_weights`)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest
import torch

from dpcn.train.distributed import RANK_SEED_STRIDE, Ranks, setup

pytestmark = pytest.mark.slow  # end-to-end: real processes, seconds each


def torchrun(tmp_path, *flags: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [*cmd, "-m", "dpcn.cli", "train", *flags],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def rows(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_one_process_is_rank_zero_of_one():
    if "WORLD_SIZE" in os.environ:
        pytest.skip("running under a launcher")
    ranks, device = setup()
    assert ranks == Ranks(0, 1) and ranks.main and ranks.seed(5) == 5
    assert device == torch.device("cpu")
    assert Ranks(1, 2).seed(5) == 5 + RANK_SEED_STRIDE and not Ranks(1, 2).main


def test_stage1_under_torchrun_with_two_ranks(tmp_path):
    out = tmp_path / "s1"
    flags = ["--envs", "2", "--agents", "4", "--map", "random:10x10:0.1", "--rollout-steps", "8"]
    flags += ["--imitation-share", "0.5", "--il-coef", "0.1", "--minibatches", "1", "--seed", "3"]
    res = torchrun(tmp_path, "intention", *flags, "--total-agent-steps", "512", "--out", str(out))
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    got = rows(out / "metrics.csv")
    # each iteration is 8 steps x 2 envs x 4 agents on each of the 2 ranks
    assert [int(r["agent_steps"]) for r in got] == [128, 256, 384, 512]
    assert (out / "final.pt").is_file()
    assert res.stdout.count("done:") == 1  # rank 1 is quiet
    ck = torch.load(out / "final.pt", weights_only=True)
    assert ck["step"] == 512


def test_stage2_under_torchrun_with_two_ranks(tmp_path):
    out = tmp_path / "s2"
    flags = ["--envs", "2", "--agents", "6", "--map", "random:10x10:0.1", "--episode-steps", "16"]
    flags += ["--total-updates", "3", "--warm-start-updates", "2", "--seed", "3"]
    res = torchrun(tmp_path, "pnse", *flags, "--out", str(out))
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    got = rows(out / "metrics.csv")
    assert [r["kind"] for r in got] == ["supervised", "supervised", "reinforce"]
    assert (out / "final.pt").is_file()

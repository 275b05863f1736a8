"""Guided heuristic channels (`guidance="guide"`): the option of the intention network
that computes observation channels 4..7 along each agent's congestion-aware guide path.
The env writes them, both engines run a guided network alike, the checkpoint records the
option and every layer refuses a network on observations it was not trained on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from dpcn import _core
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.eval.planner import RunOptions, network_guidance, run_guidance
from dpcn.eval.runner import run_setting
from dpcn.eval.suites import get_suite, select_settings
from dpcn.nets.checkpoint import CheckpointError
from dpcn.nets.export import export_weights
from dpcn.nets.intention import SIZES, IntentionNet, load_checkpoint, save_checkpoint

HEURISTIC = _core.OBS_CHANNEL_NAMES.index("heuristic_up")
STAY = 0


def lifelong_env(guidance: str, threads: int = 1) -> DPCNEnv:
    cfg = EnvConfig(
        map="training-structured",
        agents=48,
        envs=2,
        lifelong=True,
        max_steps=64,
        guidance=guidance,
        threads=threads,
    )
    env = DPCNEnv(cfg)
    env.reset(3)
    return env


def centre_marks(env: DPCNEnv) -> np.ndarray:
    """bool [A, 4]: the heuristic bits at each agent's own cell (up, down, left, right)."""
    f = env.fov
    return env.obs[:, HEURISTIC : HEURISTIC + 4, f // 2, f // 2] > 0.5


def test_guided_channels_tell_the_move_the_guided_expert_makes():
    """Guided PIBT (the lifelong expert) follows its guides: where an agent moves, the
    guided centre bits mark that move alone far more often than the paper's bits, which
    mark two equally short moves on many cells; the other channels and v_i are the
    paper's."""
    plain, guided = lifelong_env("distance"), lifelong_env("guide")
    assert (plain.guidance, guided.guidance) == ("distance", "guide")
    only = {"distance": 0, "guide": 0}
    moves = 0
    for _ in range(40):
        for env in (plain, guided):
            env.observe()
        np.testing.assert_array_equal(plain.obs[:, :HEURISTIC], guided.obs[:, :HEURISTIC])
        np.testing.assert_array_equal(plain.vec, guided.vec)
        expert = guided.expert_probs().argmax(1)
        plain.expert_probs()  # the same expert move: its priorities advance alike
        moving = expert != STAY
        moves += int(moving.sum())
        for env in (plain, guided):
            marks = centre_marks(env)
            one = marks.sum(1) == 1
            hit = marks[np.arange(len(expert)), np.maximum(expert - 1, 0)]
            only[env.guidance] += int((moving & one & hit).sum())
        for env in (plain, guided):
            env.probs[:] = np.eye(5, dtype=np.float32)[expert]
            env.intend(sample=False)
            env.negotiate("max-id")
            env.step()
    assert moves > 1000
    assert only["guide"] / moves > 0.9, only
    assert only["guide"] > only["distance"] * 1.3, only


def guided_checkpoint(tmp_path, guidance: str = "guide") -> str:
    """The shipped network's weights as a guided network (how a guided fine-tune starts):
    trained weights give peaked p_i, whose order float rounding cannot flip."""
    from dpcn.checkpoints import INTENTION

    net = IntentionNet(dataclasses.replace(SIZES["small"], guidance=guidance))
    net.load_state_dict(load_checkpoint(INTENTION)[0].state_dict())
    path = tmp_path / f"{guidance}.pt"
    save_checkpoint(path, net, args={}, step=0)
    export_weights(path, path.with_suffix(".safetensors"))
    return str(path)


def test_checkpoint_records_guidance_and_refuses_other_observations(tmp_path):
    path = guided_checkpoint(tmp_path)
    net, _ = load_checkpoint(path, guidance="guide")
    assert net.cfg.guidance == "guide"
    assert network_guidance(path) == "guide"
    assert network_guidance(path.replace(".pt", ".safetensors")) == "guide"
    with pytest.raises(CheckpointError, match="guidance='guide'"):
        load_checkpoint(path, guidance="distance")
    with pytest.raises(ValueError, match="guidance 'nope'"):
        dataclasses.replace(SIZES["small"], guidance="nope")
    # the native engine refuses a guided network on the paper's observations
    planner = _core.NativePlanner(
        RunOptions(suite="x", policy="learned", winner="max-id").spec(),
        path.replace(".pt", ".safetensors"),
        None,
    )
    env = lifelong_env("distance")
    with pytest.raises(_core.ConfigError, match="guidance"):
        env.step_native(planner)
    with pytest.raises(_core.ConfigError, match="guidance"):
        _core.World([_core.Source.parse("training", 4)], guidance="nope")


def test_a_checkpoint_from_before_the_option_reads_as_the_papers_channels(tmp_path):
    from dpcn.checkpoints import INTENTION

    ck = torch.load(INTENTION, weights_only=False)
    assert "guidance" not in ck["net_config"]
    assert load_checkpoint(INTENTION, guidance="distance")[0].cfg.guidance == "distance"
    assert network_guidance(str(INTENTION)) == "distance"


def test_runs_build_their_envs_with_the_networks_guidance(tmp_path):
    path = guided_checkpoint(tmp_path)
    assert run_guidance(RunOptions(suite="x", policy=f"checkpoint:{path}")) == "guide"
    assert run_guidance(RunOptions(suite="x", policy="expert")) == "distance"
    assert run_guidance(RunOptions(suite="x", policy="learned")) == "distance"


def test_learned_runs_the_shipped_lifelong_network_in_lifelong_mapf():
    """Two networks ship: `learned` names the one-shot one (the paper's channels) in
    one-shot MAPF and the guided lifelong one in lifelong MAPF, each named apart in the
    planner's name; both are .safetensors exports of their .pt."""
    from dpcn.checkpoints import INTENTION, INTENTION_LIFELONG, shipped_intention

    assert shipped_intention(False) == INTENTION and shipped_intention(True) == INTENTION_LIFELONG
    one_shot = RunOptions(suite="x", policy="learned")
    lifelong = RunOptions(suite="x", policy="learned", lifelong=True)
    assert (run_guidance(one_shot), run_guidance(lifelong)) == ("distance", "guide")
    assert one_shot.planner()["name"] == "learned+pnse"
    assert lifelong.planner()["name"] == "learned-lifelong+pnse"
    assert load_checkpoint(INTENTION_LIFELONG, guidance="guide")[0].cfg.guidance == "guide"
    from dpcn.nets.export import weights_mismatch

    assert (
        weights_mismatch(INTENTION_LIFELONG, INTENTION_LIFELONG.with_suffix(".safetensors")) is None
    )


def test_shipped_networks_by_name():
    """`--policy checkpoint:NAME` runs a shipped network by name (the guided one-shot
    network has no `learned` default of its own), with its own guidance; an unknown name
    is a missing file, named."""
    from dpcn.checkpoints import INTENTION_ONESHOT, SHIPPED
    from dpcn.eval import EvalError
    from dpcn.eval.planner import checkpoint_path
    from dpcn.nets.export import weights_mismatch

    assert checkpoint_path("checkpoint:oneshot") == str(INTENTION_ONESHOT)
    assert set(SHIPPED) == {"small", "oneshot", "lifelong"}
    assert all(p.is_file() for p in SHIPPED.values())
    opt = RunOptions(suite="x", policy="checkpoint:oneshot")
    assert run_guidance(opt) == "guide"
    assert opt.planner()["name"] == "checkpoint:oneshot+pnse"
    assert run_guidance(RunOptions(suite="x", policy="checkpoint:small")) == "distance"
    exported = INTENTION_ONESHOT.with_suffix(".safetensors")
    assert weights_mismatch(INTENTION_ONESHOT, exported) is None
    with pytest.raises(EvalError, match="no checkpoint at nosuch"):
        checkpoint_path("checkpoint:nosuch")


def per_instance(rec):
    return [{k: v for k, v in r.items() if k not in ("et", "wall_s")} for r in rec["per_instance"]]


@pytest.mark.parametrize("shield", ["none", "pibt"])
def test_native_and_torch_play_a_guided_network_alike(tmp_path, shield):
    """Same lifelong instances, same seeds: the native planner and torch (guided
    observations written by the core for both) give the same episodes, at 1 and 2
    threads."""
    path = guided_checkpoint(tmp_path)
    setting = select_settings(get_suite("pogema-lifelong-warehouse"), ["warehouse_32a"], 2)[0]
    setting = type(setting)(**{**setting.__dict__, "max_steps": 32})
    base = RunOptions(
        suite="pogema-lifelong-warehouse",
        policy=f"checkpoint:{path}",
        winner="max-id",
        shield=shield,
        lifelong=True,
        envs=2,
        threads=1,
    )
    native = per_instance(run_setting(setting, dataclasses.replace(base, engine="native")))
    assert native == per_instance(run_setting(setting, dataclasses.replace(base, engine="torch")))
    assert native == per_instance(
        run_setting(setting, dataclasses.replace(base, engine="native", threads=2))
    )
    assert all(r["collisions"] == 0 for r in native)

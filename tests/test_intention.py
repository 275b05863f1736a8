"""The intention network, its checkpoints, the PIBT expert, and stage-1 training."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from dpcn.env import DPCNEnv, EnvConfig
from dpcn.nets.intention import (
    SIZES,
    AgentLayout,
    IntentionNet,
    IntentionPolicy,
    count_parameters,
    load_checkpoint,
    save_checkpoint,
)


def test_attention_never_crosses_envs_and_padding_does_not_leak():
    torch.manual_seed(0)
    net = IntentionNet(SIZES["small"]).eval()
    layout = AgentLayout.from_offsets([0, 3, 8])  # env 0: 3 agents (padded to 5), env 1: 5
    obs, vec = torch.rand(8, 8, 3, 3), torch.rand(8, 11)
    state = tuple(torch.rand_like(s) for s in net.initial_state(8))
    with torch.no_grad():
        a = net(obs, vec, state, layout)[0]
        obs2, vec2 = obs.clone(), vec.clone()
        obs2[3:], vec2[3:] = torch.rand(5, 8, 3, 3), torch.rand(5, 11)
        state2 = tuple(s.clone() for s in state)
        for s in state2:
            s[3:] = torch.rand_like(s[3:])
        b = net(obs2, vec2, state2, layout)[0]
        # env 0 alone, without padding to env 1's size
        c = net(obs[:3], vec[:3], tuple(s[:3] for s in state), AgentLayout.from_offsets([0, 3]))[0]
    assert torch.allclose(a[:3], b[:3], atol=1e-6), "env 1 changed env 0's outputs"
    assert not torch.allclose(a[3:], b[3:]), "env 1's outputs should depend on its inputs"
    assert torch.allclose(a[:3], c, atol=1e-6), "padding slots leaked into attention"


def test_messages_matter_within_an_env():
    torch.manual_seed(1)
    net = IntentionNet(SIZES["small"]).eval()
    layout = AgentLayout.from_offsets([0, 4])
    obs, vec = torch.rand(4, 8, 3, 3), torch.rand(4, 11)
    h, c, m = (torch.rand_like(s) for s in net.initial_state(4))
    m2 = m.clone()
    m2[3] += 1.0
    with torch.no_grad():
        a = net(obs, vec, (h, c, m), layout)[0]
        b = net(obs, vec, (h, c, m2), layout)[0]
    assert not torch.allclose(a[0], b[0]), "agent 0 must read agent 3's message"


def test_sizes_are_named_configs():
    small, paper = IntentionNet(SIZES["small"]), IntentionNet(SIZES["paper"])
    assert count_parameters(small) < 500_000
    assert 4_000_000 < count_parameters(paper) < 12_000_000
    out = paper(
        torch.rand(2, 8, 3, 3),
        torch.rand(2, 11),
        paper.initial_state(2),
        AgentLayout.from_offsets([0, 2]),
    )
    assert out[0].shape == (2, 5)


def test_checkpoint_round_trip_and_mismatches(tmp_path):
    net = IntentionNet(SIZES["small"])
    path = tmp_path / "a.pt"
    save_checkpoint(path, net, args={"x": 1}, step=7)
    loaded, ck = load_checkpoint(path, fov=3, vec_len=11)
    assert ck["step"] == 7 and ck["args"] == {"x": 1} and "versions" in ck
    for k, v in net.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k])
    with pytest.raises(ValueError, match="fov=3, but the env has fov=5"):
        load_checkpoint(path, fov=5)
    with pytest.raises(ValueError, match="vectors of 11 fields"):
        load_checkpoint(path, vec_len=12)
    # weights of another size under this size's name
    bad = torch.load(path, weights_only=False)
    bad["state_dict"] = IntentionNet(SIZES["paper"]).state_dict()
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="do not match size 'small'"):
        load_checkpoint(tmp_path / "bad.pt")
    torch.save({"hello": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not an intention checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    (tmp_path / "junk.pt").write_text("not a checkpoint")
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")


def test_expert_solves_without_collisions():
    env = DPCNEnv(
        EnvConfig(
            map="random:20x20:0.2", agents=12, envs=4, mode="train", episodes=8, max_steps=256
        )
    )
    env.reset(3)
    episodes = []
    for _ in range(2000):
        env.intend(env.expert_probs(), sample=False)
        # PIBT's joint moves are collision-free: negotiation finds nothing to do.
        assert env.conflict_sets().n == 0
        episodes += env.step()[4]["episodes"]
        if not env.active.any():
            break
    assert len(episodes) == 8
    assert all(e["collisions"] == 0 for e in episodes)
    assert np.mean([e["solved"] for e in episodes]) >= 0.75


def test_policy_drives_an_env_and_resets_state_on_done():
    env = DPCNEnv(EnvConfig(map="random:10x10:0.1", agents=3, envs=2, max_steps=5))
    env.reset(0)
    pol = IntentionPolicy(IntentionNet(SIZES["small"]).eval(), env)
    for _ in range(5):
        probs, ci = pol.act(env)
        assert np.allclose(probs.sum(1), 1, atol=1e-5) and ci.shape[0] == 6
        env.step_fused(probs, "max-id")
        pol.reset_done(env.dones)
    assert env.dones.all()  # the step limit ended both episodes
    assert all(float(s.abs().sum()) == 0 for s in pol.state)


def test_tiny_ppo_run_improves_return(tmp_path):
    from dpcn.train.ppo import PPOArgs, train

    args = PPOArgs(
        map="random:10x10:0.1",
        agents=4,
        envs=4,
        rollout_steps=32,
        total_agent_steps=4 * 4 * 32 * 12,
        imitation_share=0.0,
        minibatches=2,
        out=str(tmp_path / "run"),
        seed=0,
        checkpoint_every=1000,
    )
    hist = train(args)["history"]
    first, last = hist[0]["reward"], np.mean([h["reward"] for h in hist[-3:]])
    assert last > first + 0.05, (first, last)
    assert (tmp_path / "run" / "final.pt").exists()
    assert (tmp_path / "run" / "metrics.csv").read_text().count("\n") == len(hist) + 1


def test_imitation_lowers_the_cross_entropy(tmp_path):
    from dpcn.train.ppo import PPOArgs, train

    args = PPOArgs(
        map="random:10x10:0.1",
        agents=4,
        envs=4,
        rollout_steps=32,
        total_agent_steps=4 * 4 * 32 * 10,
        imitation_share=1.0,
        learning_rate=3e-3,
        out=str(tmp_path / "il"),
        seed=0,
        checkpoint_every=1000,
    )
    hist = train(args)["history"]
    assert all(h["kind"] == "imitation" for h in hist)
    assert np.mean([h["il_loss"] for h in hist[-3:]]) < hist[0]["il_loss"] - 0.2


def test_eval_with_a_checkpoint(tmp_path):
    from dpcn.eval.planner import RunOptions
    from dpcn.eval.runner import run_setting
    from dpcn.eval.suites import get_suite

    net = IntentionNet(dataclasses.replace(SIZES["small"]))
    save_checkpoint(tmp_path / "c.pt", net, args={}, step=0)
    setting = dataclasses.replace(get_suite("quick").settings[0], instances=2)
    opt = RunOptions(suite="quick", policy=f"checkpoint:{tmp_path}/c.pt", envs=2, threads=1)
    rec = run_setting(setting, opt)
    assert rec["collisions"] == 0 and len(rec["per_instance"]) == 2


def test_training_is_deterministic_and_resumes(tmp_path):
    from dpcn.train.config import PPOArgs
    from dpcn.train.ppo import train

    def run(out, **kw):
        args = PPOArgs(
            map="random:10x10:0.1",
            agents=3,
            envs=2,
            rollout_steps=16,
            total_agent_steps=3 * 2 * 16 * 4,
            imitation_share=0.5,
            out=str(tmp_path / out),
            seed=5,
            checkpoint_every=2,
            **kw,
        )
        return train(args)["history"]

    keys = ("kind", "reward", "pg_loss", "il_loss", "v_loss")
    a, b = run("a"), run("b")
    # repr: NaN (the loss an iteration did not compute) compares equal to itself
    assert [[repr(h[k]) for k in keys] for h in a] == [[repr(h[k]) for k in keys] for h in b]
    # resume from the checkpoint after 2 iterations: the counters carry on
    ck = tmp_path / "a" / f"ckpt_{3 * 2 * 16 * 2}.pt"
    c = run("c", resume=str(ck))
    assert c[0]["iteration"] == 3 and c[-1]["agent_steps"] == a[-1]["agent_steps"]


def test_resume_trims_metrics_and_carries_elapsed_time(tmp_path):
    import csv

    import torch

    from dpcn.train.config import PPOArgs
    from dpcn.train.ppo import train

    out = tmp_path / "run"
    kw = dict(
        map="random:10x10:0.1",
        agents=3,
        envs=2,
        rollout_steps=16,
        imitation_share=0.5,
        out=str(out),
        seed=5,
        checkpoint_every=2,
    )
    train(PPOArgs(total_agent_steps=3 * 2 * 16 * 3, **kw))  # iterations 1..3, ckpt at 2
    ck = out / f"ckpt_{3 * 2 * 16 * 2}.pt"
    saved = torch.load(ck, weights_only=True)
    assert saved["extra"]["elapsed_s"] > 0
    # resume into the same directory: row 3 (past the checkpoint) must not be kept twice
    train(PPOArgs(total_agent_steps=3 * 2 * 16 * 4, resume=str(ck), **kw))
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    # the seconds column goes on from the checkpoint's elapsed time
    assert float(rows[2]["seconds"]) >= saved["extra"]["elapsed_s"]


def test_resume_takes_the_learning_rate_from_the_command_line(tmp_path):
    import torch

    from dpcn.train.config import PPOArgs
    from dpcn.train.ppo import train

    kw = dict(map="random:10x10:0.1", agents=3, envs=2, rollout_steps=16, seed=5)
    kw.update(imitation_share=1.0, checkpoint_every=1)
    train(PPOArgs(total_agent_steps=3 * 2 * 16, out=str(tmp_path / "a"), **kw))
    ck = tmp_path / "a" / f"ckpt_{3 * 2 * 16}.pt"
    saved = torch.load(ck, weights_only=True)["optimizer"]
    assert saved["param_groups"][0]["lr"] == PPOArgs().learning_rate
    out = tmp_path / "b"
    train(
        PPOArgs(
            total_agent_steps=3 * 2 * 16 * 2, out=str(out), resume=str(ck), learning_rate=1e-5, **kw
        )
    )
    resumed = torch.load(out / f"ckpt_{3 * 2 * 16 * 2}.pt", weights_only=True)["optimizer"]
    assert resumed["param_groups"][0]["lr"] == 1e-5
    assert resumed["state"]  # Adam's moments came along


def test_dagger_with_the_lacam_teacher_on_mixed_maps_and_team_sizes(tmp_path):
    """The training campaign's stage-1 set-up: the student drives, LaCAM labels, envs hold different
    team sizes on paper and structured training maps; the cross-entropy falls."""
    from dpcn.train.ppo import PPOArgs, make_env, train

    kw = dict(
        map="training-mixed",
        agent_ladder="4,8",
        envs=4,
        rollout_steps=32,
        imitation_share=1.0,
        imitation_drive="policy",
        teacher="lacam",
        teacher_nodes=500,
        learning_rate=3e-3,
        seed=0,
        checkpoint_every=1000,
    )
    env = make_env(PPOArgs(**kw))
    assert list(np.diff(env.agent_offsets)) == [4, 8, 4, 8]
    hist = train(PPOArgs(total_agent_steps=24 * 32 * 10, out=str(tmp_path / "d"), **kw))["history"]
    assert all(h["kind"] == "imitation" for h in hist)
    assert np.mean([h["il_loss"] for h in hist[-3:]]) < hist[0]["il_loss"]


def test_mixed_drive_and_map_mix(tmp_path):
    """--imitation-drive mixed draws who drives per iteration; --map-mix gives every source
    every rung of the ladder; a bad drive name is refused before any work."""
    from dpcn.train.ppo import PPOArgs, env_sources, make_env, train

    kw = dict(
        map_mix="random:12x12:0.1,training-structured",
        agent_ladder="3,5",
        envs=4,
        rollout_steps=16,
        imitation_share=1.0,
        imitation_drive="mixed",
        dagger_share=0.5,
        teacher="lacam",
        teacher_nodes=300,
        seed=0,
        checkpoint_every=1000,
    )
    env = make_env(PPOArgs(**kw))
    assert list(np.diff(env.agent_offsets)) == [3, 5, 3, 5]
    maps = [spec for spec, _ in env_sources(PPOArgs(**kw))]
    assert maps == ["random:12x12:0.1"] * 2 + ["training-structured"] * 2
    hist = train(PPOArgs(total_agent_steps=16 * 16 * 4, out=str(tmp_path / "m"), **kw))["history"]
    assert len(hist) == 4 and all(h["kind"] == "imitation" for h in hist)
    with pytest.raises(ValueError, match="imitation-drive"):
        train(PPOArgs(imitation_drive="polciy", out=str(tmp_path / "x")))


def test_training_sources_with_structured_maps():
    from dpcn._core import Source

    sides = {10, 25, 40}  # the paper's training sizes
    plain = Source.parse("training", 4)
    mixed = Source.parse("training-mixed", 4)
    structured = Source.parse("training-structured", 4)
    assert all(plain.instance(1, g).height in sides for g in range(30))
    heights = [mixed.instance(1, g).height for g in range(60)]
    assert any(h in sides for h in heights) and any(h not in sides for h in heights)
    assert sum(structured.instance(1, g).height not in sides for g in range(30)) > 20


def test_training_small_maps_are_pogema_sized_and_bounded():
    from dpcn._core import ConfigError, Source

    small = Source.parse("training-small", 48)
    shapes = {(small.instance(2, g).height, small.instance(2, g).width) for g in range(40)}
    assert all(17 <= h <= 21 and 17 <= w <= 21 for h, w in shapes)
    assert len(shapes) > 5
    assert (
        small.instance(2, 7).to_map() == Source.parse("training-small", 48).instance(2, 7).to_map()
    )
    with pytest.raises(ConfigError, match="small training maps"):
        Source.parse("training-small", 500)


def test_lifelong_training_imitates_pibt_and_logs_throughput(tmp_path):
    """`--lifelong`: episodes run the whole --episode-steps (never solved), the metrics
    log goals reached per timestep, imitation of PIBT lowers the cross-entropy; the
    one-shot LaCAM teacher is refused with a clear error."""
    from dpcn.train.config import ArgsError
    from dpcn.train.ppo import PPOArgs, train

    args = PPOArgs(
        map="random:10x10:0.1",
        agents=4,
        envs=4,
        rollout_steps=32,
        episode_steps=32,
        total_agent_steps=4 * 4 * 32 * 10,
        imitation_share=1.0,
        learning_rate=3e-3,
        out=str(tmp_path / "ll"),
        seed=0,
        checkpoint_every=1000,
        lifelong=True,
    )
    hist = train(args)["history"]
    # every env ends one episode per 32-step iteration, at the step limit
    assert [h["episodes"] for h in hist] == [4 * (i + 1) for i in range(len(hist))]
    assert all(h["sr"] == 0 for h in hist)
    # PIBT on a 10x10 map with 4 agents reaches a goal every few timesteps per agent
    assert all(0.2 < h["throughput"] < 4 for h in hist)
    assert np.mean([h["il_loss"] for h in hist[-3:]]) < hist[0]["il_loss"] - 0.2
    with pytest.raises(ArgsError, match="--lifelong with --teacher lacam"):
        train(dataclasses.replace(args, teacher="lacam"))

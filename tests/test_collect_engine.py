"""Stage-1 collection with the student's forward in Rust: from the same seed,
native and torch collection store the same rollout (actions, rewards, teacher labels
identical; the recurrent states the update replays, log-probabilities and values within
1e-4), and training follows the weights after every update."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from dpcn.checkpoints import INTENTION
from dpcn.nets.intention import SIZES, IntentionNet, load_checkpoint
from dpcn.train.config import PPOArgs
from dpcn.train.ppo import Rollout, collect, make_env, train
from dpcn.train.student import NativeStudent, TorchStudent, make_student

KW = dict(map="random:16x16:0.2", agents=6, envs=4, rollout_steps=24, seed=3, threads=2)


def one_rollout(engine: str, net: IntentionNet, *, imitate: bool) -> Rollout:
    args = PPOArgs(**KW)
    env = make_env(args)
    env.reset(args.seed)
    ro = Rollout.allocate(args.rollout_steps, env, net)
    student = make_student(engine, net, env)
    assert student.name == engine
    state, next_start = net.initial_state(env.num_agents), torch.ones(env.num_agents)
    gen = torch.Generator().manual_seed(7)
    # twice: the second rollout starts from the state the first one left
    for _ in range(2):
        state, next_start, _ = collect(
            env,
            student,
            ro,
            state,
            next_start,
            imitate=imitate,
            teacher_drives=imitate,
            labelled=True,
            teacher="pibt",
            gen=gen,
        )
    return ro


@pytest.mark.parametrize("imitate", [False, True], ids=["sampled", "teacher-driven"])
def test_native_collection_stores_what_torch_collection_stores(imitate):
    net, _ = load_checkpoint(INTENTION)
    a, b = one_rollout("native", net, imitate=imitate), one_rollout("torch", net, imitate=imitate)
    for name in ("actions", "expert", "rewards", "starts", "obs", "vec"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    assert a.starts[1:].sum() > 0  # episodes ended inside the rollout: the state was reset
    for name in ("logprobs", "values"):
        assert (getattr(a, name) - getattr(b, name)).abs().max() < 1e-4, name
    for sa, sb in zip(a.stored, b.stored, strict=True):
        assert sa.abs().max() > 0.01  # a real state, not zeros throughout
        assert (sa - sb).abs().max() < 1e-4


def test_native_training_follows_the_updates(tmp_path):
    """Three PPO iterations: if the native student missed an update, iterations 2 and 3
    would sample from stale weights and their rewards and losses would part from torch's."""
    kw = dict(
        KW,
        rollout_steps=16,
        total_agent_steps=3 * 4 * 6 * 16,
        imitation_share=0.0,
        bptt=8,
        learning_rate=1e-2,
        checkpoint_every=1000,
    )
    runs = {
        e: train(PPOArgs(collect_engine=e, out=str(tmp_path / e), **kw))["history"]
        for e in ("native", "torch")
    }
    assert len(runs["native"]) == 3
    for n, t in zip(runs["native"], runs["torch"], strict=True):
        assert n["reward"] == t["reward"]
        for k in ("pg_loss", "v_loss", "entropy"):
            assert abs(n[k] - t[k]) < 1e-3, (k, n[k], t[k])
    ck = {e: torch.load(tmp_path / e / "final.pt", weights_only=True)["state_dict"] for e in runs}
    for k, v in ck["torch"].items():
        assert (ck["native"][k] - v).abs().max() < 1e-3, k


def test_auto_picks_native_for_the_small_size_only():
    env = make_env(PPOArgs(**KW))
    small = IntentionNet(SIZES["small"])
    paper = IntentionNet(dataclasses.replace(SIZES["paper"]))
    assert isinstance(make_student("auto", small, env), NativeStudent)
    assert isinstance(make_student("auto", paper, env), TorchStudent)
    with pytest.raises(ValueError, match="collect-engine torch"):
        make_student("native", paper, env)
    with pytest.raises(ValueError, match="collect-engine"):
        train(PPOArgs(collect_engine="rust"))

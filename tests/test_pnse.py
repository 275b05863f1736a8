"""PNSE (the pointer network), eq. C6's REINFORCE, and test-time negotiation with PNSE."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dpcn import _core
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.nets.intention import SIZES, IntentionNet, IntentionPolicy
from dpcn.nets.pnse import (
    MEMBER_FEATURES,
    PNSE,
    PNSEConfig,
    PNSEWinner,
    load_checkpoint,
    save_checkpoint,
)
from dpcn.train.reinforce import c6_weights, reinforce_loss


def test_pointer_is_a_distribution_over_real_members_and_order_invariant():
    torch.manual_seed(0)
    net = PNSE(PNSEConfig(hidden_dim=8, width=16))
    h, f = torch.rand(3, 5, 8), torch.rand(3, 5, MEMBER_FEATURES)
    mask = torch.tensor([[1, 1, 0, 0, 0], [1, 1, 1, 1, 1], [1, 1, 1, 0, 0]], dtype=torch.bool)
    p = net(h, f, mask).exp()
    assert torch.allclose(p.sum(1), torch.ones(3), atol=1e-6)
    assert (p[~mask] == 0).all() and (p[mask] > 0).all()
    # padding content is ignored
    h2, f2 = h.clone(), f.clone()
    h2[~mask], f2[~mask] = 7.0, -3.0
    assert torch.allclose(net(h2, f2, mask).exp(), p, atol=1e-6)
    # listing the members in another order permutes the output the same way
    perm = torch.tensor([2, 0, 1, 3, 4])
    pp = net(h[:, perm], f[:, perm], mask[2:3].expand(3, -1)[:, perm] | False)
    ref = net(h, f, mask[2:3].expand(3, -1)).exp()
    assert torch.allclose(pp.exp(), ref[:, perm], atol=1e-6)


def test_c6_weights_and_loss_by_hand():
    # One env, two timesteps. t=0: two super-agents, team reward -1.0; t=1: one, -0.5.
    team = np.array([[-1.0], [-0.5]])
    supers = np.array([[2.0], [1.0]])
    w = c6_weights(team, supers, gamma=0.95)
    g0 = -1.0 + 0.95 * -0.5  # team discounted return from t=0
    assert w[0, 0] == pytest.approx(g0 / 2)
    assert w[1, 0] == pytest.approx(-0.5 / 1)
    # three decisions: two at t=0 with chosen log-probs log 0.5, log 0.25; one at t=1, log 0.8
    logp = torch.log(torch.tensor([0.5, 0.25, 0.8]))
    weights = torch.tensor([w[0, 0], w[0, 0], w[1, 0]], dtype=torch.float32)
    by_hand = -(np.log(0.5) * g0 / 2 + np.log(0.25) * g0 / 2 + np.log(0.8) * -0.5) / 3
    assert reinforce_loss(logp, weights).item() == pytest.approx(by_hand, rel=1e-6)
    # no decision at a timestep: weight 0
    assert c6_weights(team, np.zeros_like(supers), 0.95).tolist() == [[0.0], [0.0]]


def test_checkpoint_round_trip_and_mismatch(tmp_path):
    net = PNSE(PNSEConfig(hidden_dim=64))
    save_checkpoint(tmp_path / "p.pt", net, args={}, step=3, intention="x.pt")
    loaded, ck = load_checkpoint(tmp_path / "p.pt", hidden_dim=64)
    assert ck["step"] == 3 and ck["intention"] == "x.pt"
    with pytest.raises(ValueError, match="hidden states of size 64"):
        load_checkpoint(tmp_path / "p.pt", hidden_dim=256)
    torch.save({"format": "dpcn-intention-v1"}, tmp_path / "i.pt")
    with pytest.raises(ValueError, match="not a PNSE checkpoint"):
        load_checkpoint(tmp_path / "i.pt")


def assert_collision_free(traj: np.ndarray, env_of_agent: np.ndarray):
    """traj [T+1, A, 2] positions; agents of one env never share a cell or swap."""
    key = env_of_agent[None, :, None] * 10_000 + traj[:, :, :1] * 100 + traj[:, :, 1:]
    key = key[..., 0]
    for t in range(1, len(traj)):
        assert len(np.unique(key[t])) == key.shape[1], f"vertex collision at step {t}"
        step = np.abs(traj[t] - traj[t - 1]).sum(1)
        assert (step <= 1).all(), f"jump at step {t}"
        prev = {k: i for i, k in enumerate(key[t - 1])}
        for i, k in enumerate(key[t]):
            j = prev.get(k)
            if j is not None and j != i and key[t][j] == key[t - 1][i]:
                raise AssertionError(f"swap of agents {i} and {j} at step {t}")


@pytest.mark.parametrize("seed", range(6))
def test_test_mode_negotiation_with_pnse_never_collides(seed):
    torch.manual_seed(seed)
    env = DPCNEnv(
        EnvConfig(
            map="random:12x12:0.3",
            agents=30,
            envs=3,
            max_steps=40,
            mode="test",
            max_rounds=3,
            seed=seed,
        )
    )
    env.reset(seed)
    policy = IntentionPolicy(IntentionNet(SIZES["small"]).eval(), env)
    winner = PNSEWinner(PNSE(PNSEConfig(hidden_dim=64)).eval(), env, policy)
    traj = [env.positions().copy()]
    decided = 0
    for _ in range(40):
        probs, _ = policy.act(env)
        env.intend(probs)
        decided += env.negotiate(winner)
        env.step(compute_rewards=False)
        if env.dones.any():
            break
        traj.append(env.positions().copy())
    assert decided > 0, "the scene should need PNSE decisions"
    assert_collision_free(np.array(traj), env.env_of_agent)


def corridor_source():
    # Agent 0 must pass the junction first: if agent 1 (coming down) wins the junction,
    # it parks on its goal (1,3) and cuts agent 0 off from (1,4) for good.
    blocked = np.array([[1, 1, 0, 1, 1], [0, 0, 0, 0, 0]], dtype=np.uint8)
    starts = np.array([[1, 1], [0, 2]], dtype=np.int32)
    goals = np.array([[1, 4], [1, 3]], dtype=np.int32)
    return _core.Source.instances([_core.Instance.from_arrays(blocked, starts, goals)])


def test_stage2_learns_the_winner_that_solves_the_corridor(tmp_path):
    from dpcn.train.config import ReinforceArgs
    from dpcn.train.reinforce import train

    def p_agent0_wins(path):
        net, _ = load_checkpoint(path)
        env = DPCNEnv(
            EnvConfig(agents=2, envs=1, mode="train", greedy_eps=0.0, max_steps=12),
            sources=[corridor_source()],
        )
        env.reset(0)
        env.intend(env.greedy_probs(), sample=False)
        sets = env.conflict_sets()
        assert sets.n == 1 and sets.members[0, :2].tolist() == [0, 1]
        from dpcn.nets.pnse import set_inputs

        h, f, m = set_inputs(sets, torch.zeros(2, 64), env.intentions(), env.vec)
        with torch.no_grad():
            return float(net(h, f, m).exp()[0, 0])

    args = ReinforceArgs(
        intention="greedy",
        envs=8,
        agents=2,
        episode_steps=12,
        total_updates=1,
        learning_rate=3e-2,
        baseline="mean",
        out=str(tmp_path / "r0"),
        seed=0,
        checkpoint_every=1000,
    )
    before = p_agent0_wins(train(args, sources=[corridor_source()] * 8)["checkpoint"])
    args.total_updates, args.out = 40, str(tmp_path / "r1")
    res = train(args, sources=[corridor_source()] * 8)
    after = p_agent0_wins(res["checkpoint"])
    assert after > max(before, 0.5) + 0.2, (before, after)
    assert res["history"][-1]["sr"] > res["history"][0]["sr"] or res["history"][-1]["sr"] == 1


def test_teacher_targets_pick_the_one_member_that_agrees():
    from dpcn.train.reinforce import teacher_targets

    members = np.array([[0, 1, -1, -1, -1], [2, 3, 4, -1, -1], [5, 6, -1, -1, -1]])
    intentions = np.array([1, 2, 3, 3, 0, 4, 4])
    teacher = np.array([0, 2, 3, 3, 1, 1, 2])  # set 1: two agree; set 2: none
    assert teacher_targets(members, intentions, teacher).tolist() == [1, -1, -1]


def test_supervised_warm_start_follows_the_teacher(tmp_path):
    """The PNSE warm start: LaCAM labels each conflict set's winner; PNSE's agreement
    with those labels rises and the loss falls, then REINFORCE takes over."""
    from dpcn.train.config import ReinforceArgs
    from dpcn.train.reinforce import train

    args = ReinforceArgs(
        intention="greedy",
        envs=8,
        agents=2,
        episode_steps=12,
        total_updates=12,
        warm_start_updates=10,
        teacher="lacam",
        learning_rate=3e-2,
        out=str(tmp_path / "w"),
        seed=0,
        checkpoint_every=1000,
    )
    hist = train(args, sources=[corridor_source()] * 8)["history"]
    kinds = [h["kind"] for h in hist]
    assert kinds == ["supervised"] * 10 + ["reinforce"] * 2
    assert hist[0]["loss"] > 0.5  # a coin at first: ln 2
    assert np.mean([h["loss"] for h in hist[6:10]]) < 0.1
    assert all(h["agreement"] == 1.0 for h in hist[6:10])

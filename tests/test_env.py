"""dpcn.env.DPCNEnv: buffers allocated once, zero-copy torch views, the timestep."""

from __future__ import annotations

import numpy as np
import pytest

from dpcn import ConfigError, DPCNEnv, EnvConfig, Instance, Source
from dpcn.env import default_max_steps

SMALL = EnvConfig(map="random:12x12:0.2", agents=6, envs=4, episodes=12, seed=5)

BUFFERS = (
    "obs vec probs rewards dones active env_of_agent set_env set_members set_kind set_cell winners"
).split()


def ptr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def run_all(env: DPCNEnv, fused: bool = False, rule="max-id", sample=True) -> list[dict]:
    env.reset()
    episodes: list[dict] = []
    while env.active.any():
        env.greedy_probs()
        if fused:
            *_, info = env.step_fused(winner=rule, sample=sample)
        else:
            env.intend(sample=sample)
            env.negotiate(rule)
            *_, info = env.step()
        episodes += info["episodes"]
    return episodes


def test_buffers_shapes_and_dtypes():
    env = DPCNEnv(SMALL)
    a, e = 24, 4
    assert env.obs.shape == (a, 8, 3, 3) and env.obs.dtype == np.float32
    assert env.vec.shape[0] == a and env.probs.shape == (a, 5)
    assert env.rewards.shape == (a,) and env.dones.shape == (e,) and env.dones.dtype == np.uint8
    assert env.set_members.shape == (a, 5) and env.winners.dtype == np.int32
    assert env.env_of_agent.tolist() == [i for i in range(e) for _ in range(6)]
    for name in BUFFERS:
        assert getattr(env, name).flags.c_contiguous, name


def test_zero_copy_pointers_never_change():
    torch = pytest.importorskip("torch")
    env = DPCNEnv(SMALL)
    before = {name: ptr(getattr(env, name)) for name in BUFFERS}
    tensors = {"obs": env.obs_t, "vec": env.vec_t, "probs": env.probs_t, "rewards": env.rewards_t}
    tptr = {k: t.data_ptr() for k, t in tensors.items()}
    obs, vec = env.reset()
    assert obs is env.obs and vec is env.vec
    for _ in range(30):
        env.greedy_probs()
        env.intend()
        env.negotiate("hr")
        obs, vec, rewards, dones, info = env.step()
        assert obs is env.obs and rewards is env.rewards and dones is env.dones
        assert info["active"] is env.active
    for _ in range(5):
        env.greedy_probs()
        env.step_fused(winner="random")
    assert {name: ptr(getattr(env, name)) for name in BUFFERS} == before
    assert {k: t.data_ptr() for k, t in tensors.items()} == tptr
    assert env.obs_t is tensors["obs"]  # made once
    for k, t in tensors.items():
        assert t.data_ptr() == ptr(getattr(env, k))
        assert np.shares_memory(t.numpy(), getattr(env, k))
    # a value Rust writes is visible through the tensor
    env.obs.fill(-1.0)
    assert bool((env.obs_t == -1).all())
    env.observe()
    assert bool(((env.obs_t == 0) | (env.obs_t == 1)).all()) and float(env.obs_t.sum()) > 0
    env.greedy_probs()
    assert torch.allclose(env.probs_t.sum(1), torch.ones(env.num_agents))
    assert float(env.rewards_t.abs().sum()) > 0  # rewards of the last step (-0.3 per move)


def test_episode_budget_and_autoreset():
    env = DPCNEnv(SMALL)
    eps = run_all(env)
    assert sorted(r["episode"] for r in eps) == list(range(12))
    assert all(r["env"] == r["episode"] % 4 for r in eps)
    assert all(r["collisions"] == 0 for r in eps)
    assert not env.active.any()
    # env e plays e, e+4, e+8: the observation after a done is the next episode's first
    env.reset()
    first = env.instance(0).starts.copy()
    assert np.array_equal(env.positions()[:6], first)


def test_fused_equals_round_by_round_and_python_rule():
    for mode in ("test", "train"):
        cfg = EnvConfig(**{**SMALL.__dict__, "mode": mode, "agents": 20, "map": "random:10x10:0.2"})
        a = run_all(DPCNEnv(cfg))
        b = run_all(DPCNEnv(cfg), fused=True)
        assert a == b
        assert sum(r["conflict_sets"] for r in a) > 0

    def max_id(sets):  # members ascending, -1 padded: the last real member has the max id
        return (sets.members >= 0).sum(axis=1) - 1

    cfg = EnvConfig(**{**SMALL.__dict__, "agents": 20, "map": "random:10x10:0.2"})
    assert run_all(DPCNEnv(cfg), rule=max_id) == run_all(DPCNEnv(cfg), rule="max-id")


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("steps", [1, 7, 64])
def test_many_timesteps_per_call_equal_the_lockstep_loop(steps, threads):
    """step_builtin(K): each env plays K timesteps on its own in one call; the episodes
    (and the last observations) are those of the lockstep greedy + step_fused loop."""
    from dataclasses import replace

    for rule, mode in (("max-id", "test"), ("random", "train")):
        cfg = replace(SMALL, threads=threads, mode=mode, envs=5, episodes=13)
        want = run_all(DPCNEnv(cfg), fused=True, rule=rule)
        env = DPCNEnv(cfg)
        env.reset()
        got, calls, timesteps = [], 0, 0
        while env.active.any():
            obs, vec, dones, info = env.step_builtin("greedy", rule, True, steps)
            got += info["episodes"]
            calls += 1
            timesteps += info["steps"]
            assert int(dones.sum()) == len(info["episodes"])

        # no rewards are computed on this path (the records' reward stays 0)
        # and episodes finish in another order across calls
        def drop(eps):
            return sorted(
                ({k: v for k, v in e.items() if k != "reward"} for e in eps),
                key=lambda e: e["episode"],
            )

        assert drop(got) == drop(want) and len(got) == 13
        assert timesteps == sum(e["steps"] for e in got)
        assert calls <= -(-max(e["steps"] for e in got) * 3 // steps) + 1
    with pytest.raises(ConfigError, match="pnse"):
        env.step_builtin("greedy", "pnse", True, 4)


def test_conflict_sets_views():
    env = DPCNEnv(EnvConfig(map="random:6x6:0.0", agents=20, envs=3, seed=1))
    env.reset()
    env.greedy_probs()
    env.intend()
    sets = env.conflict_sets()
    assert sets.n > 0
    assert sets.members.shape == (sets.n, 5) and np.shares_memory(sets.members, env.set_members)
    assert ((sets.members >= 0).sum(1) >= 2).all()
    assert set(sets.kind.tolist()) <= {0, 1}
    own = env.env_of_agent[sets.members[:, 0]]
    assert np.array_equal(own, sets.env)


def test_export_round_trip(tmp_path):
    env = DPCNEnv(SMALL)
    env.reset()
    m, s = env.export(2, tmp_path)
    back = Instance.from_files(str(m), str(s))
    inst = env.instance(2)
    assert np.array_equal(back.starts, inst.starts) and np.array_equal(back.goals, inst.goals)
    assert np.array_equal(back.blocked, inst.blocked)


def test_map_file_without_scen(tmp_path):
    inst = Instance.random(20, 20, 0.2, 4, 0, 0)
    m = tmp_path / "m.map"
    inst.write(str(m), str(tmp_path / "m.scen"))
    env = DPCNEnv(EnvConfig(map=str(m), agents=5, envs=2, episodes=4))
    eps = run_all(env)
    assert len(eps) == 4
    # each episode draws its own agents on the same map
    env.reset()
    assert not np.array_equal(env.instance(0).starts, env.instance(1).starts)
    with pytest.raises(ConfigError, match="needs map=FILE.map"):
        DPCNEnv(EnvConfig(scen=str(tmp_path / "m.scen")))


def test_max_steps_defaults():
    assert default_max_steps(40, 40) == 256 and default_max_steps(100, 100) == 512
    assert default_max_steps(151, 20) == 1024
    assert DPCNEnv(EnvConfig(map="random:100x100:0.1", envs=1)).max_steps == 512
    assert DPCNEnv(EnvConfig(map="training", envs=1)).max_steps == 256
    env = DPCNEnv(sources=[Source.random(8, 8, 0.1, 3), Source.random(9, 9, 0.1, 2)])
    assert env.num_envs == 2 and env.num_agents == 5


def test_config_errors():
    with pytest.raises(ConfigError, match="fov"):
        DPCNEnv(EnvConfig(fov=4))
    with pytest.raises(ConfigError, match="agents"):
        DPCNEnv(EnvConfig(map="random:4x4:0.5", agents=20))
    env = DPCNEnv(SMALL)
    env.reset()
    probs = env.greedy_probs()
    probs[7] = np.nan
    with pytest.raises(ValueError, match=r"`probs`\[7\]"):
        env.intend()


@pytest.mark.parametrize("rule", ["max-id", "hr", "random"])
def test_negotiate_by_name_is_one_core_call_equal_to_rounds_from_python(rule):
    """env.negotiate("max-id") is the bound World.negotiate; driving the same rule round by
    round from Python (a callable asking the core for its winners) must give the same
    joint moves, episodes and decision-round counts."""
    cfg = EnvConfig(map="random:12x12:0.3", agents=10, envs=3, episodes=6, seed=2, mode="test")
    a, b = DPCNEnv(cfg), DPCNEnv(cfg)

    def core_winners(sets):
        w = b.winners[: sets.n]
        b._world.builtin_winners(rule, w)
        return w.copy()

    a.reset()
    b.reset()
    total = 0
    for _ in range(60):
        a.greedy_probs()
        b.greedy_probs()
        a.intend()
        b.intend()
        ra, rb = a.negotiate(rule), b.negotiate(core_winners)
        assert ra == rb
        total += ra
        ia, ib = a.step()[4], b.step()[4]
        assert ia["episodes"] == ib["episodes"]
        assert np.array_equal(a.positions(), b.positions())
    assert total > 0, "the scene should need decisions"


def test_reset_seconds_counts_autoresets_and_restarts_at_reset():
    env = DPCNEnv(EnvConfig(map="random:12x12:0.2", agents=4, envs=2, max_steps=3, seed=1))
    env.reset()
    first = env.reset_seconds()
    assert first > 0  # the two initial loads
    for _ in range(7):  # the step limit ends an episode every 3 steps: autoresets
        env.greedy_probs()
        env.step_fused()
    assert env.reset_seconds() > first
    env.reset()
    assert env.reset_seconds() > 0

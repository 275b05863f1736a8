"""dpcn as a PettingZoo ParallelEnv: PettingZoo's own API test, the same episodes as
the engine driven directly, termination when solved, truncation at the step limit, clear
errors."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo", reason="the rl extra (pip install 'dpcn[rl]') is missing")

from pettingzoo.test import parallel_api_test  # noqa: E402

from dpcn.env import DPCNEnv, EnvConfig  # noqa: E402
from dpcn.pettingzoo import parallel_env  # noqa: E402


@pytest.mark.parametrize("lifelong", [False, True])
def test_pettingzoos_parallel_api_test_passes(lifelong):
    env = parallel_env(map="random:12x12:0.2", agents=6, lifelong=lifelong, max_steps=40)
    parallel_api_test(env, num_cycles=200)


def test_spaces_hold_the_observations_and_the_five_actions():
    env = parallel_env(map="random:10x10:0.1", agents=4)
    obs, infos = env.reset(seed=3)
    assert env.agents == env.possible_agents == [f"agent_{i}" for i in range(4)]
    space = env.observation_space("agent_0")
    assert space["obs"].shape == (8, 3, 3) and space["vec"].shape == env.engine.vec.shape[1:]
    assert all(space.contains(o) for o in obs.values())
    assert env.action_space("agent_0").n == 5


def test_the_same_episode_as_the_engine_driven_directly():
    """Random actions through the ParallelEnv, and the same actions through DPCNEnv's
    intend / negotiate / step: the same positions, rewards and observations."""
    pz = parallel_env(map="random:14x14:0.2", agents=10, seed=5)
    pz.reset()
    ref = DPCNEnv(EnvConfig(map="random:14x14:0.2", agents=10, envs=1, mode="train", seed=5))
    ref.reset(5)
    rng = np.random.default_rng(0)
    eye = np.eye(5, dtype=np.float32)
    for _ in range(60):
        act = rng.integers(0, 5, 10)
        obs, rew, term, trunc, _ = pz.step({a: int(v) for a, v in zip(pz.agents, act, strict=True)})
        ref.probs[:] = eye[act]
        ref.intend(sample=False)
        ref.negotiate("max-id")
        o, v, r, d, _ = ref.step()
        assert not d[0]
        np.testing.assert_array_equal(pz.state(), ref.positions())
        np.testing.assert_array_equal([rew[a] for a in pz.agents], r)
        np.testing.assert_array_equal(np.stack([obs[a]["obs"] for a in pz.agents]), o)
        np.testing.assert_array_equal(np.stack([obs[a]["vec"] for a in pz.agents]), v)


def test_solved_episodes_terminate_and_the_step_limit_truncates():
    pz = parallel_env(map="random:12x12:0.1", agents=4, seed=2)
    pz.reset()
    expert = pz.engine  # the PIBT expert of the same env solves this sparse team
    steps = 0
    while pz.agents:
        act = expert.expert_probs().argmax(1)
        step = {a: int(v) for a, v in zip(pz.agents, act, strict=True)}
        obs, rew, term, trunc, infos = pz.step(step)
        steps += 1
    assert all(term.values()) and not any(trunc.values())
    assert infos["agent_0"]["episode"]["solved"] and infos["agent_0"]["episode"]["steps"] == steps
    # staying forever: truncated at the step limit
    pz = parallel_env(map="random:12x12:0.1", agents=4, seed=2, max_steps=7)
    pz.reset()
    for _ in range(7):
        _, _, term, trunc, _ = pz.step({})
    assert not pz.agents and all(trunc.values()) and not any(term.values())
    with pytest.raises(RuntimeError, match="reset"):
        pz.step({})


def test_seeds_give_the_same_episodes_and_unseeded_resets_move_on():
    a, b = parallel_env(agents=6), parallel_env(agents=6)
    starts = []
    for env in (a, b):
        env.reset(seed=11)
        first = env.state()
        env.reset()
        starts.append((first, env.state()))
    np.testing.assert_array_equal(starts[0][0], starts[1][0])
    np.testing.assert_array_equal(starts[0][1], starts[1][1])
    assert not np.array_equal(starts[0][0], starts[0][1])


def test_bad_actions_and_options_are_clear_errors():
    env = parallel_env(agents=2)
    env.reset()
    with pytest.raises(ValueError, match="agent_1: action 7"):
        env.step({"agent_1": 7})
    with pytest.raises(ValueError, match="winner 'pnse'"):
        parallel_env(winner="pnse")

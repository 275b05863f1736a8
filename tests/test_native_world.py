"""The student's forward in Rust for stage-1 collection: one call runs every
env of a world on its threads, matching torch's batched forward (logits, value, c_i and
the new state), independent of the thread count, and following weight updates."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dpcn import _core
from dpcn.checkpoints import INTENTION
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.nets.export import export_weights
from dpcn.nets.intention import AgentLayout, IntentionNet, load_checkpoint


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    path = tmp_path_factory.mktemp("weights") / "intention.safetensors"
    export_weights(INTENTION, path)
    return path


def make_env(threads: int) -> DPCNEnv:
    cfg = EnvConfig(map="random:20x20:0.2", agents=13, envs=3, mode="test", threads=threads)
    env = DPCNEnv(cfg)
    env.reset(5)
    return env


def buffers(env: DPCNEnv, native, seed: int):
    a = env.num_agents
    rng = np.random.default_rng(seed)
    state = [
        (rng.standard_normal((a, native.lstm)) * 0.5).astype(np.float32),
        (rng.standard_normal((a, native.lstm)) * 0.5).astype(np.float32),
        np.tanh(rng.standard_normal((a, native.msg_dim))).astype(np.float32),
    ]
    out = [
        np.zeros((a, 5), np.float32),
        np.zeros(a, np.float32),
        np.zeros((a, native.lstm), np.float32),
    ]
    return state, out


def torch_step(net, env, state):
    lay = AgentLayout.from_offsets(env.agent_offsets)
    with torch.no_grad():
        logits, value, ci, new = net(
            torch.from_numpy(env.obs),
            torch.from_numpy(env.vec),
            tuple(torch.from_numpy(s.copy()) for s in state),
            lay,
        )
    return [logits.numpy(), value.numpy(), ci.numpy()], [s.numpy() for s in new]


def run_native(native, env, state, out):
    h, c, m = state
    logits, value, hidden = out
    native.forward_world(env._world, env.obs, env.vec, h, c, m, logits, value, hidden)


def test_forward_world_matches_torch_over_two_steps(weights):
    net, _ = load_checkpoint(INTENTION)
    native = _core.NativeIntention(str(weights))
    env = make_env(threads=2)
    state, out = buffers(env, native, seed=1)
    ref_state = [s.copy() for s in state]
    for _ in range(2):
        ref_out, ref_state = torch_step(net, env, ref_state)
        run_native(native, env, state, out)
        for got, ref in zip(out + state, ref_out + ref_state, strict=True):
            assert np.abs(got - ref).max() < 1e-4
        # attention must stay inside each env: outputs differ across envs
        assert not np.allclose(out[0][:13], out[0][13:26])


def test_forward_world_does_not_depend_on_threads(weights):
    native = _core.NativeIntention(str(weights))
    results = []
    for threads in (1, 2):
        env = make_env(threads)
        state, out = buffers(env, native, seed=2)
        run_native(native, env, state, out)
        results.append(state + out)
    for a, b in zip(*results, strict=True):
        np.testing.assert_array_equal(a, b)


def test_set_weights_follows_torch_updates(weights):
    net, _ = load_checkpoint(INTENTION)
    torch.manual_seed(0)
    student = IntentionNet(net.cfg)  # fresh weights, as after some updates
    native = _core.NativeIntention(str(weights))
    native.set_weights({k: v.detach().numpy() for k, v in student.state_dict().items()})
    env = make_env(threads=2)
    state, out = buffers(env, native, seed=3)
    ref_out, ref_state = torch_step(student, env, state)
    run_native(native, env, state, out)
    for got, ref in zip(out + state, ref_out + ref_state, strict=True):
        assert np.abs(got - ref).max() < 1e-4
    partial = {k: v.detach().numpy() for k, v in student.state_dict().items() if k != "mix.bias"}
    with pytest.raises(_core.ConfigError, match="mix.bias"):
        native.set_weights(partial)


def test_forward_world_checks_shapes(weights):
    native = _core.NativeIntention(str(weights))
    env = make_env(threads=1)
    state, out = buffers(env, native, seed=4)
    out[1] = np.zeros(env.num_agents + 1, np.float32)
    with pytest.raises(ValueError, match="value"):
        run_native(native, env, state, out)

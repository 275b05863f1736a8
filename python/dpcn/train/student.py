"""The student's forward pass in stage-1 collection: torch, or the same network in Rust
(the student's forward in Rust, torch only for the update).

Both engines take and return the recurrent state (h, c, m^{t-1}) as torch tensors, so the
rollout stores exactly what the update replays whichever engine collected it. The native
engine keeps its own copy of the weights: ``sync(net)`` copies torch's in after every
update. Native and torch agree within 1e-4 (max abs; float sums in another order), so the
sampled actions match as long as no uniform draw falls within that distance of a
cumulative-probability boundary (tests/test_collect_engine.py checks one iteration).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from dpcn.env import DPCNEnv
from dpcn.nets.intention import AgentLayout, IntentionNet

ENGINES = ("auto", "native", "torch")

State = tuple[torch.Tensor, torch.Tensor, torch.Tensor]


def native_supported(net: IntentionNet) -> bool:
    """The Rust forward implements the MLP encoder (the ``small`` size) only."""
    return net.cfg.encoder == "mlp"


class TorchStudent:
    """The torch forward without gradients, all agents of all envs in one batch."""

    name = "torch"

    def __init__(self, net: IntentionNet, env: DPCNEnv):
        self.net = net
        self.device = next(net.parameters()).device
        self.layout = AgentLayout.from_offsets(env.agent_offsets).to(self.device)

    def sync(self, net: IntentionNet) -> None:
        """Nothing to copy: this is the trained network itself."""

    def __call__(self, env: DPCNEnv, state: State) -> tuple[torch.Tensor, torch.Tensor, State]:
        """(logits [A, 5], value [A], new state) for the env's current observations, on
        the CPU (where the rollout is) whatever the network's device."""
        on = self.device
        with torch.no_grad():
            out = self.net(
                env.obs_t.to(on), env.vec_t.to(on), tuple(s.to(on) for s in state), self.layout
            )
        logits, value, _, new = (x.cpu() if torch.is_tensor(x) else x for x in out)
        return logits, value, tuple(s.cpu() for s in new)


class NativeStudent:
    """`NativeIntention.forward_world`: every env of the world on its threads, writing
    into buffers allocated once; the returned tensors are views of those buffers, valid
    until the next call (the rollout copies what it keeps)."""

    name = "native"

    def __init__(self, net: IntentionNet, env: DPCNEnv):
        from dpcn import _core
        from dpcn.nets.export import write_safetensors

        if not native_supported(net):
            raise ValueError(
                f"--collect-engine native: the {net.cfg.name!r} size (encoder "
                f"{net.cfg.encoder!r}) has no Rust forward; use --collect-engine torch"
            )
        config = asdict(net.cfg)
        config["conv"] = list(config["conv"])
        meta = {"kind": "intention", "config": json.dumps(config), "source": "student"}
        # NativeIntention reads the architecture from a file once; weights then come
        # through set_weights, so the file is only needed while it is read.
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "student.safetensors"
            write_safetensors(path, dict(net.state_dict()), meta)
            self.native = _core.NativeIntention(str(path))
        a, cfg = env.num_agents, net.cfg
        z = np.zeros
        self.h, self.c = z((a, cfg.lstm), np.float32), z((a, cfg.lstm), np.float32)
        self.m = z((a, cfg.msg_dim), np.float32)
        self.logits, self.value = z((a, 5), np.float32), z(a, np.float32)
        self.hidden = z((a, cfg.lstm), np.float32)
        self.views = tuple(torch.from_numpy(x) for x in (self.h, self.c, self.m))

    def sync(self, net: IntentionNet) -> None:
        """Copy torch's current weights in (after every update)."""
        self.native.set_weights({k: v.detach().cpu().numpy() for k, v in net.state_dict().items()})

    def __call__(self, env: DPCNEnv, state: State) -> tuple[torch.Tensor, torch.Tensor, State]:
        for view, s in zip(self.views, state, strict=True):
            view.copy_(s)
        out = (self.logits, self.value, self.hidden)
        self.native.forward_world(env._world, env.obs, env.vec, self.h, self.c, self.m, *out)
        return torch.from_numpy(self.logits), torch.from_numpy(self.value), self.views


Student = TorchStudent | NativeStudent


def make_student(engine: str, net: IntentionNet, env: DPCNEnv) -> Student:
    """`engine` auto: native where the network has a Rust forward, else torch."""
    if engine not in ENGINES:
        raise ValueError(f"--collect-engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "torch" or (engine == "auto" and not native_supported(net)):
        return TorchStudent(net, env)
    return NativeStudent(net, env)

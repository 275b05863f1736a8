"""PNSE, the special-edition pointer network (appendix B, docs/design.md, negotiation and networks).

A conflict set is a super-agent whose "actions" are its own members, so the action set
changes from set to set (Challenge 1). As in Pointer Networks (Vinyals et al. 2015), the
output points back into the input: each member is encoded, a glimpse summarizes the set,
and additive attention scores each member against it; a softmax over the real members
(padding masked to probability 0) is the distribution over winners. Members are
encoded independently and summarized by a mean, so the output does not depend on the
order the members are listed in.

One call scores all sets of all envs of a negotiation round: inputs are [S, 5, *] with
a member mask, S the number of decision sets.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from dpcn._core import ACTION_DELTAS, MAX_SET, NUM_ACTIONS, VEC_FIELD_NAMES
from dpcn.nets.checkpoint import CheckpointError, build_config, load_weights, read, save, versions

# Row/col offset of each action (the core's; docs/design.md, conventions): stay, up, down,
# left, right.
ACTION_DELTA = torch.tensor(ACTION_DELTAS, dtype=torch.float32)
# v_i's shortest-path distance to the goal, one of the member features.
GOAL_BFS = VEC_FIELD_NAMES.index("goal_bfs")
MEMBER_FEATURES = NUM_ACTIONS + 2 + 1 + 1 + 2  # intention one-hot, offset, distance, stays, kind


@dataclass(frozen=True)
class PNSEConfig:
    hidden_dim: int = 64
    """size of c_i, the intention network's hidden state (its LSTM width)"""
    width: int = 64
    """member embedding width"""


class PNSE(nn.Module):
    def __init__(self, cfg: PNSEConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.encode = nn.Sequential(
            nn.Linear(cfg.hidden_dim + MEMBER_FEATURES, w), nn.ReLU(), nn.Linear(w, w), nn.ReLU()
        )
        self.w_member = nn.Linear(w, w, bias=False)
        self.w_glimpse = nn.Linear(w, w)
        self.v = nn.Linear(w, 1, bias=False)

    def forward(self, hidden: torch.Tensor, feats: torch.Tensor, mask: torch.Tensor):
        """hidden [S, 5, H], feats [S, 5, MEMBER_FEATURES], mask bool [S, 5] (True = real
        member). Returns log-probabilities [S, 5] (-inf on padding)."""
        e = self.encode(torch.cat([hidden, feats], dim=-1))
        m = mask.unsqueeze(-1).float()
        glimpse = (e * m).sum(1) / m.sum(1).clamp(min=1)
        scores = self.v(torch.tanh(self.w_member(e) + self.w_glimpse(glimpse)[:, None])).squeeze(-1)
        scores = scores.masked_fill(~mask, float("-inf"))
        return torch.log_softmax(scores, dim=-1)


def set_inputs(sets, hidden: torch.Tensor, intentions: np.ndarray, vec: np.ndarray):
    """PNSE's inputs for the decision sets of one round.

    ``sets``: DPCNEnv.conflict_sets(); ``hidden``: c_i of every agent [A, H];
    ``intentions``: every agent's current proposal [A]; ``vec``: the vectors v_i [A, V]
    (field 3 is the normalized BFS distance to the goal).
    Returns (hidden [S, 5, H], feats [S, 5, F], mask [S, 5]).
    """
    members = torch.from_numpy(sets.members.astype(np.int64))
    mask = members >= 0
    idx = members.clamp(min=0)
    act = torch.from_numpy(intentions.astype(np.int64))[idx]
    # Each member's proposal leads it onto the contested cell (vertex) or the other's
    # cell (edge), so its offset to the contested cell is its move's delta.
    onehot = nn.functional.one_hot(act, NUM_ACTIONS).float()
    offset = ACTION_DELTA[act]
    dist = torch.from_numpy(vec[:, GOAL_BFS])[idx].unsqueeze(-1)
    stays = (act == 0).float().unsqueeze(-1)
    kind = nn.functional.one_hot(torch.from_numpy(sets.kind.astype(np.int64)), 2).float()
    kind = kind[:, None, :].expand(-1, MAX_SET, -1)
    feats = torch.cat([onehot, offset, dist, stays, kind], dim=-1) * mask.unsqueeze(-1)
    return hidden[idx] * mask.unsqueeze(-1), feats, mask


# -- checkpoints -----------------------------------------------------------------------

CHECKPOINT_FORMAT = "dpcn-pnse-v1"
#: Keys a checkpoint must hold, and their types (checked on load).
SCHEMA = {"pnse_config": dict, "state_dict": dict, "step": int, "extra": dict}


def save_checkpoint(path, net: PNSE, *, args: dict, step: int, intention: str, extra=None):
    save(
        {
            "format": CHECKPOINT_FORMAT,
            "pnse_config": asdict(net.cfg),
            "args": args,
            "step": step,
            "intention": intention,
            "versions": versions(),
            "state_dict": net.state_dict(),
            "extra": extra or {},
        },
        path,
    )


def load_checkpoint(path, *, hidden_dim: int | None = None):
    """Load a PNSE checkpoint; a clear CheckpointError when it is something else or was
    trained on an intention network with another hidden size."""
    ck = read(path, CHECKPOINT_FORMAT, "a PNSE checkpoint", SCHEMA)
    cfg = build_config(PNSEConfig, ck["pnse_config"], path, "PNSE")
    if hidden_dim is not None and cfg.hidden_dim != hidden_dim:
        raise CheckpointError(
            f"{path}: PNSE reads hidden states of size {cfg.hidden_dim}, "
            f"but the intention network's are {hidden_dim}"
        )
    net = PNSE(cfg)
    load_weights(net, ck, path, "the PNSE config")
    return net, ck


class PNSEWinner:
    """A winner rule for DPCNEnv.negotiate: PNSE over all decision sets of a round,
    argmax (default) or sampled. Needs the intention policy's c_i of this timestep."""

    def __init__(self, net: PNSE, env, policy, sample: bool = False, generator=None):
        self.net, self.env, self.policy = net, env, policy
        self.sample, self.generator = sample, generator

    @torch.no_grad()
    def __call__(self, sets) -> np.ndarray:
        h, f, m = set_inputs(sets, self.policy.hidden, self.env.intentions(), self.env.vec)
        logp = self.net(h, f, m)
        if self.sample:
            w = torch.multinomial(logp.exp(), 1, generator=self.generator).squeeze(1)
        else:
            w = logp.argmax(-1)
        return w.numpy().astype(np.int32)

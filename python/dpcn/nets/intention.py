"""The intention network f^P of appendix A (after SCRIMP, Wang et al. 2023).

Per agent and timestep: encode the 8 x F x F observation o_i and the vector v_i, mix
them in a residual FC block, carry an LSTM cell across timesteps, attend over the
messages m^{t-1} that all agents of the same env sent at the previous step (one
multi-head attention layer with GRU gating; envs never see each other; padding is
masked), and read out c_i (eq. A1). Linear heads give the intention logits (f^L2), the
value, and the next message m_i^t (f^L1) (eq. A2).

Sizes are named configs (``SIZES``), not code forks: ``small`` (the default, trainable on
2 CPU cores) uses an MLP over the flattened view; ``paper`` uses SCRIMP's conv widths.
All agents of all envs go through one forward pass; the layout of agents onto
(env, slot) is computed once per env batch (``AgentLayout``), so no Python loop over
agents or envs runs per step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from dpcn._core import GUIDANCE, NUM_ACTIONS, OBS_CHANNELS, VEC_LEN
from dpcn.nets.checkpoint import CheckpointError, build_config, load_weights, read, save, versions


@dataclass(frozen=True)
class NetConfig:
    """Widths of one intention-network size."""

    name: str
    encoder: str
    """"mlp" over the flattened view, or "conv" (SCRIMP's stack)"""
    fov: int = 3
    vec_len: int = VEC_LEN
    obs_hidden: int = 128
    """MLP encoder width, or the last conv's channels (SCRIMP: 500)"""
    conv: tuple[int, ...] = ()
    """conv widths per group of three, e.g. (128, 256) as SCRIMP"""
    vec_hidden: int = 32
    width: int = 128
    lstm: int = 64
    msg_dim: int = 32
    heads: int = 4
    head_dim: int = 16
    ffn: int = 128
    guidance: str = "distance"
    """what the heuristic channels were computed on (`_core.GUIDANCE`): the network's
    observations, so envs that run it are built with the same"""

    def __post_init__(self) -> None:
        if self.guidance not in GUIDANCE:
            raise ValueError(f"guidance {self.guidance!r}: expected one of {', '.join(GUIDANCE)}")


SIZES: dict[str, NetConfig] = {
    "small": NetConfig(name="small", encoder="mlp"),
    "paper": NetConfig(
        name="paper",
        encoder="conv",
        obs_hidden=500,
        conv=(128, 256),
        vec_hidden=12,
        width=512,
        lstm=256,
        msg_dim=256,
        heads=8,
        head_dim=32,
        ffn=1024,
    ),
}


@dataclass
class AgentLayout:
    """Where each agent of the flat batch sits in the padded (env, slot) layout."""

    env: torch.Tensor  # long [A]
    slot: torch.Tensor  # long [A]
    pad_mask: torch.Tensor  # bool [E, Nmax], True where no agent sits
    num_envs: int
    max_agents: int

    @staticmethod
    def from_offsets(offsets) -> AgentLayout:
        """``offsets`` [E+1]: env e owns agents offsets[e]..offsets[e+1]."""
        off = torch.as_tensor(offsets, dtype=torch.long)
        counts = off[1:] - off[:-1]
        e = len(counts)
        env = torch.repeat_interleave(torch.arange(e), counts)
        slot = torch.arange(int(off[-1])) - off[:-1][env]
        nmax = int(counts.max()) if e else 0
        pad = torch.arange(nmax)[None, :] >= counts[:, None]
        return AgentLayout(env, slot, pad, e, nmax)

    def to(self, device: torch.device) -> AgentLayout:
        """The same layout with its index tensors on `device`."""
        return AgentLayout(
            self.env.to(device),
            self.slot.to(device),
            self.pad_mask.to(device),
            self.num_envs,
            self.max_agents,
        )


def _conv_stack(cfg: NetConfig) -> nn.Module:
    layers: list[nn.Module] = []
    ch = OBS_CHANNELS
    for w in cfg.conv:
        for _ in range(3):
            # kernel 2, padding 1 as SCRIMP: the 3x3 view grows to 4x4 then pools back.
            layers += [nn.Conv2d(ch, w, kernel_size=2, padding=1), nn.ReLU()]
            ch = w
        layers.append(nn.MaxPool2d(2, ceil_mode=True))
    layers += [
        nn.Conv2d(ch, cfg.obs_hidden, kernel_size=3, padding=1),
        nn.ReLU(),
        nn.AdaptiveMaxPool2d(1),
        nn.Flatten(),
    ]
    return nn.Sequential(*layers)


class GRUGate(nn.Module):
    """GTrXL's gating: mixes a sublayer's output y into the residual stream x."""

    def __init__(self, d: int):
        super().__init__()
        self.wr, self.ur = nn.Linear(d, d, bias=False), nn.Linear(d, d, bias=False)
        self.wz, self.uz = nn.Linear(d, d, bias=False), nn.Linear(d, d)
        self.wg, self.ug = nn.Linear(d, d, bias=False), nn.Linear(d, d, bias=False)
        with torch.no_grad():
            self.uz.bias.fill_(-2.0)  # start close to the identity, as GTrXL

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        r = torch.sigmoid(self.wr(y) + self.ur(x))
        z = torch.sigmoid(self.wz(y) + self.uz(x))
        h = torch.tanh(self.wg(y) + self.ug(r * x))
        return (1 - z) * x + z * h


class IntentionNet(nn.Module):
    """f^P with heads f^L1 (message), f^L2 (intention) and the value."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        view = OBS_CHANNELS * cfg.fov * cfg.fov
        if cfg.encoder == "mlp":
            self.obs_enc = nn.Sequential(nn.Flatten(), nn.Linear(view, cfg.obs_hidden), nn.ReLU())
        elif cfg.encoder == "conv":
            self.obs_enc = _conv_stack(cfg)
        else:
            raise ValueError(f"NetConfig.encoder = {cfg.encoder!r}: expected 'mlp' or 'conv'")
        self.vec_enc = nn.Sequential(nn.Linear(cfg.vec_len, cfg.vec_hidden), nn.ReLU())
        self.mix = nn.Linear(cfg.obs_hidden + cfg.vec_hidden, cfg.width)
        self.res = nn.Sequential(
            nn.Linear(cfg.width, cfg.width), nn.ReLU(), nn.Linear(cfg.width, cfg.width)
        )
        self.lstm = nn.LSTMCell(cfg.width, cfg.lstm)
        d_attn = cfg.heads * cfg.head_dim
        self.q = nn.Linear(cfg.lstm, d_attn)
        self.k = nn.Linear(cfg.msg_dim, d_attn)
        self.v = nn.Linear(cfg.msg_dim, d_attn)
        self.attn_out = nn.Linear(d_attn, cfg.lstm)
        self.gate1 = GRUGate(cfg.lstm)
        self.ffn = nn.Sequential(
            nn.LayerNorm(cfg.lstm),
            nn.Linear(cfg.lstm, cfg.ffn),
            nn.ReLU(),
            nn.Linear(cfg.ffn, cfg.lstm),
        )
        self.gate2 = GRUGate(cfg.lstm)
        self.policy = nn.Linear(cfg.lstm, NUM_ACTIONS)  # f^L2
        self.value = nn.Linear(cfg.lstm, 1)
        self.message = nn.Linear(cfg.lstm, cfg.msg_dim)  # f^L1
        with torch.no_grad():
            self.policy.weight.mul_(0.01)  # near-uniform intentions at the start (CleanRL)
            self.policy.bias.zero_()

    def initial_state(self, num_agents: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Zero (h, c, m) for a new episode."""
        z = torch.zeros
        return (
            z(num_agents, self.cfg.lstm),
            z(num_agents, self.cfg.lstm),
            z(num_agents, self.cfg.msg_dim),
        )

    def attend(
        self,
        h: torch.Tensor,
        msg: torch.Tensor,
        layout: AgentLayout,
        comm_mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Each agent's query h_i over the previous messages of its own env's agents.

        ``comm_mask`` (bool [E, Nmax, Nmax], True = may not attend) restricts attention,
        e.g. to a communication radius on large maps.
        """
        cfg = self.cfg
        e, n = layout.num_envs, layout.max_agents
        d = cfg.heads * cfg.head_dim
        q = h.new_zeros(e, n, d)
        k = h.new_zeros(e, n, d)
        v = h.new_zeros(e, n, d)
        q[layout.env, layout.slot] = self.q(h)
        k[layout.env, layout.slot] = self.k(msg)
        v[layout.env, layout.slot] = self.v(msg)
        split = lambda t: t.view(e, n, cfg.heads, cfg.head_dim).transpose(1, 2)  # noqa: E731
        blocked = layout.pad_mask[:, None, None, :]
        if comm_mask is not None:
            blocked = blocked | comm_mask[:, None, :, :]
        # An agent always sees its own message, so no row is fully masked.
        eye = torch.eye(n, dtype=torch.bool)[None, None]
        attn_mask = ~(blocked & ~eye)
        out = F.scaled_dot_product_attention(split(q), split(k), split(v), attn_mask=attn_mask)
        out = out.transpose(1, 2).reshape(e, n, d)
        return self.attn_out(out[layout.env, layout.slot])

    def forward(
        self,
        obs: torch.Tensor,
        vec: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
        layout: AgentLayout,
        comm_mask: torch.Tensor | None = None,
    ):
        """One timestep for all agents.

        obs f32 [A, 8, F, F], vec f32 [A, V], state (h, c, m^{t-1}) each [A, *].
        Returns (logits [A, 5], value [A], c_i [A, lstm], new state (h, c, m^t)).
        """
        h, c, msg = state
        x = torch.cat([self.obs_enc(obs), self.vec_enc(vec)], dim=-1)
        x = F.relu(self.mix(x))
        x = F.relu(x + self.res(x))
        h, c = self.lstm(x, (h, c))
        y = self.gate1(h, self.attend(h, msg, layout, comm_mask))
        ci = self.gate2(y, self.ffn(y))
        logits = self.policy(ci)
        value = self.value(ci).squeeze(-1)
        new_msg = torch.tanh(self.message(ci))
        return logits, value, ci, (h, c, new_msg)


def count_parameters(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())


def flops_per_agent_step(cfg: NetConfig, agents_per_env: int) -> int:
    """Multiply-adds x 2 of one agent's forward pass (dense layers and attention)."""
    net = IntentionNet(cfg)
    macs = 0
    for m in net.modules():
        if isinstance(m, nn.Linear):
            macs += m.in_features * m.out_features
        elif isinstance(m, nn.LSTMCell):
            macs += 4 * m.hidden_size * (m.input_size + m.hidden_size)
        elif isinstance(m, nn.Conv2d):
            # output positions of a 3x3 view through the stack, bounded by 4x4
            macs += m.in_channels * m.out_channels * m.kernel_size[0] * m.kernel_size[1] * 16
    d = cfg.heads * cfg.head_dim
    macs += 2 * agents_per_env * d  # scores and weighted sum over the env's agents
    return 2 * macs


def config_dict(cfg: NetConfig) -> dict:
    return asdict(cfg)


# -- checkpoints -----------------------------------------------------------------------

CHECKPOINT_FORMAT = "dpcn-intention-v1"
#: Keys a checkpoint must hold, and their types (checked on load).
SCHEMA = {"net_config": dict, "state_dict": dict, "step": int, "extra": dict}


def save_checkpoint(
    path,
    net: IntentionNet,
    *,
    args: dict,
    step: int,
    optimizer: torch.optim.Optimizer | None = None,
    extra: dict | None = None,
):
    """Self-describing checkpoint: format, network config, training args, step, versions."""
    save(
        {
            "format": CHECKPOINT_FORMAT,
            "net_config": asdict(net.cfg),
            "args": args,
            "step": step,
            "versions": versions(),
            # on the CPU whatever device trained it, so every checkpoint reads the same
            "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
            "optimizer": optimizer.state_dict() if optimizer is not None else None,
            "extra": extra or {},
        },
        path,
    )


def load_checkpoint(
    path, *, fov: int | None = None, vec_len: int | None = None, guidance: str | None = None
):
    """Load an intention checkpoint; returns (net, checkpoint dict).

    Fails with a clear CheckpointError when the file is not an intention checkpoint, or when
    its FOV / vector length / guidance do not match the env it is meant for. Checkpoints
    from before the guidance option read as the paper's distance channels.
    """
    ck = read(path, CHECKPOINT_FORMAT, "an intention checkpoint", SCHEMA)
    cfg_d = dict(ck["net_config"])
    cfg_d["conv"] = tuple(cfg_d.get("conv", ()))
    cfg = build_config(NetConfig, cfg_d, path, "network")
    if fov is not None and cfg.fov != fov:
        raise CheckpointError(
            f"{path}: checkpoint was trained with fov={cfg.fov}, but the env has fov={fov}"
        )
    if guidance is not None and cfg.guidance != guidance:
        raise CheckpointError(
            f"{path}: checkpoint was trained with guidance={cfg.guidance!r} (its heuristic "
            f"channels), but the env has guidance={guidance!r}"
        )
    if vec_len is not None and cfg.vec_len != vec_len:
        raise CheckpointError(
            f"{path}: checkpoint expects vectors of {cfg.vec_len} fields, "
            f"the engine writes {vec_len}"
        )
    net = IntentionNet(cfg)
    load_weights(net, ck, path, f"size {cfg.name!r}")
    return net, ck


class IntentionPolicy:
    """Runs a trained intention network over all agents of a DPCNEnv, one forward pass
    per timestep, carrying each agent's (h, c, m) and clearing it when its env resets.

    ``act(env)`` writes p_i into ``env.probs`` and returns it, plus c_i for PNSE.
    """

    def __init__(self, net: IntentionNet, env, comm_radius: int | None = None):
        self.net = net
        self.env = env
        self.layout = AgentLayout.from_offsets(env.agent_offsets)
        self.state = net.initial_state(env.num_agents)
        self.env_of_agent = torch.from_numpy(env.env_of_agent.astype("int64"))
        self.comm_radius = comm_radius
        self.hidden: torch.Tensor | None = None

    def reset_done(self, dones) -> None:
        """Zero the state of agents whose env just started a new episode."""
        d = torch.from_numpy(dones.astype(bool))[self.env_of_agent]
        if d.any():
            keep = (~d).float()[:, None]
            self.state = tuple(s * keep for s in self.state)

    def comm_mask(self) -> torch.Tensor | None:
        if self.comm_radius is None:
            return None
        lay = self.layout
        pos = torch.from_numpy(self.env.positions().astype("int64"))
        p = pos.new_full((lay.num_envs, lay.max_agents, 2), 1 << 20)
        p[lay.env, lay.slot] = pos
        dist = (p[:, :, None, :] - p[:, None, :, :]).abs().sum(-1)
        return dist > self.comm_radius

    @torch.no_grad()
    def act(self, env) -> tuple:
        logits, _, ci, self.state = self.net(
            env.obs_t, env.vec_t, self.state, self.layout, self.comm_mask()
        )
        env.probs_t.copy_(torch.softmax(logits, dim=-1))
        self.hidden = ci
        return env.probs, ci

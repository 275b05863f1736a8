"""dpcn's engine as a PettingZoo ``ParallelEnv`` (``pip install 'dpcn[rl]'``).

One env of the batched engine (``dpcn.env.DPCNEnv`` with one env): every agent acts at
every timestep (PettingZoo's parallel API), its observation is the paper's (the 8 x F x F
channels and the vector v_i, as ``gymnasium.spaces.Dict(obs=Box, vec=Box)``) and its
action one of the five (0 stay, 1 up, 2 down, 3 left, 4 right). The joint move goes
through dpcn's negotiation before it is executed, so it never collides: clashing
intentions form conflict sets, the winner rule picks each set's winner and, in `train`
mode (the default), the others stay and are charged the collision reward of Table A1 (in
`test` mode they re-sample, which needs p_i: with one action per agent they stay too).
Rewards are Table A1's; an episode ends for all agents together: `terminations` when
every agent stands on its goal (one-shot MAPF), `truncations` at the step limit (always,
in lifelong MAPF).

    from dpcn.pettingzoo import parallel_env
    env = parallel_env(map="random:20x20:0.2", agents=8, seed=0)
    observations, infos = env.reset(seed=42)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

Vectorized trainers (Sample Factory, PufferLib, RLlib's multi-agent batches) are served
better by ``DPCNEnv`` itself: E envs x N agents in flat, preallocated arrays, one core
call per timestep (docs/pettingzoo.md has the adapter).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from dpcn._core import FIXED_WINNER_RULES, NUM_ACTIONS, OBS_CHANNELS, VEC_LEN
from dpcn.env import DPCNEnv, EnvConfig


def parallel_env(**kwargs: Any) -> DPCNParallelEnv:
    """A PettingZoo ``ParallelEnv`` over one dpcn env; keyword arguments are
    ``DPCNParallelEnv``'s."""
    return DPCNParallelEnv(**kwargs)


class DPCNParallelEnv(ParallelEnv):
    """One dpcn env under PettingZoo's parallel API (see the module docstring).

    Arguments: ``map`` (a source as ``EnvConfig.map``: ``random:HxW:DENSITY``,
    ``training``, a ``.map`` file), ``scen`` (its starts and goals), ``agents``,
    ``max_steps`` (None: the paper's step limit for the map), ``winner`` (the fixed rule
    that picks each conflict set's winner: max-id, hr, random), ``mode`` (train: losers
    stay), ``lifelong``, ``guidance``, ``fov``, ``blocking`` (the block term of the
    reward), ``seed`` (the instances' and draws' seed when ``reset`` gets none).
    """

    metadata = {"name": "dpcn_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        map: str = "random:20x20:0.2",
        scen: str | None = None,
        agents: int = 8,
        max_steps: int | None = None,
        winner: str = "max-id",
        mode: str = "train",
        lifelong: bool = False,
        guidance: str = "distance",
        fov: int = 3,
        blocking: bool = False,
        seed: int = 0,
        render_mode: str | None = None,
    ):
        if winner not in FIXED_WINNER_RULES:
            raise ValueError(f"winner {winner!r}: expected one of {', '.join(FIXED_WINNER_RULES)}")
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: dpcn draws with `dpcn solve --animate`")
        self.render_mode = None
        self.winner = winner
        self._env = DPCNEnv(
            EnvConfig(
                map=map,
                scen=scen,
                agents=agents,
                envs=1,
                max_steps=max_steps,
                fov=fov,
                mode=mode,
                blocking=blocking,
                threads=1,
                seed=seed,
                lifelong=lifelong,
                guidance=guidance,
            )
        )
        self._seed, self._resets = seed, 0
        self.possible_agents = [f"agent_{i}" for i in range(self._env.num_agents)]
        self.agents: list[str] = []
        f = self._env.fov
        self._observation_space = spaces.Dict(
            {
                "obs": spaces.Box(0.0, 1.0, (OBS_CHANNELS, f, f), np.float32),
                "vec": spaces.Box(-np.inf, np.inf, (VEC_LEN,), np.float32),
            }
        )
        self._action_space = spaces.Discrete(NUM_ACTIONS)
        self._eye = np.eye(NUM_ACTIONS, dtype=np.float32)

    @property
    def engine(self) -> DPCNEnv:
        """The dpcn env underneath (its buffers, positions, goals, instance)."""
        return self._env

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_space

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        # One copy per timestep, each agent's entry a view into it: observations a
        # trainer keeps stay as they were when the engine writes the next ones.
        obs, vec = self._env.obs.copy(), self._env.vec.copy()
        return {a: {"obs": o, "vec": v} for a, o, v in zip(self.agents, obs, vec, strict=True)}

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict]]:
        """A new episode, a function of the seed alone: ``reset(seed=s)`` plays seed s's
        instance and draws; each ``reset()`` without a seed after it the next seed's
        (s+1, s+2, ...; the constructor's seed before any)."""
        if seed is not None:
            self._seed, self._resets = seed, 0
        self._env.reset(self._seed + self._resets)
        self._resets += 1
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> tuple[dict, dict, dict, dict, dict]:
        """Negotiate and execute one joint move. Agents missing from ``actions`` stay."""
        if not self.agents:
            raise RuntimeError("the episode has ended: call reset()")
        act = np.fromiter((actions.get(a, 0) for a in self.possible_agents), np.int64)
        bad = np.flatnonzero((act < 0) | (act >= NUM_ACTIONS))
        if bad.size:
            a = self.possible_agents[bad[0]]
            raise ValueError(f"{a}: action {actions[a]!r} is not one of 0..{NUM_ACTIONS - 1}")
        env = self._env
        env.probs[:] = self._eye[act]
        env.intend(sample=False)
        env.negotiate(self.winner)
        # No autoreset: the episode's last observation is its own, and `reset` starts
        # the next one (PettingZoo's contract).
        _, _, rewards, dones, info = env.step(compute_rewards=True, autoreset=False)
        ended = bool(dones[0])
        record = info["episodes"][0] if ended and info["episodes"] else None
        solved = bool(record and record["solved"])
        observations = self._observations()
        rew = dict(zip(self.agents, rewards.tolist(), strict=True))
        term = dict.fromkeys(self.agents, ended and solved)
        trunc = dict.fromkeys(self.agents, ended and not solved)
        infos: dict[str, dict] = {a: {} for a in self.agents}
        if record is not None:
            for a in self.agents:
                infos[a]["episode"] = record
        if ended:
            self.agents = []
        return observations, rew, term, trunc, infos

    def state(self) -> np.ndarray:
        """int32 [N, 2]: every agent's (row, col)."""
        return self._env.positions().copy()

    def close(self) -> None:
        pass

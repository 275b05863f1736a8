"""The batched environment (PufferLib / EnvPool style) over the Rust world.

Every buffer is a C-contiguous NumPy array allocated once in ``DPCNEnv.__init__``;
the engine writes into them in place and ``step`` returns the very same arrays, so
``torch.from_numpy`` views (``obs_t``, ``vec_t``, ``probs_t``, ``rewards_t``) always see
the latest values without a copy. Per-agent arrays have a row per agent of every env
(A rows: env e owns rows ``agent_offsets[e]:agent_offsets[e+1]``); per-env arrays have a
row per env (E rows). There is no Python loop over agents or envs.

One timestep, driven from Python::

    env = DPCNEnv(EnvConfig(map="random:40x40:0.3", agents=8, envs=16))
    obs, vec = env.reset()
    probs = policy(obs, vec)            # or env.greedy_probs()
    env.intend(probs)
    env.negotiate("max-id")             # or a callable: ConflictSets -> winners
    obs, vec, rewards, dones, info = env.step()
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dpcn._core import (
    MAX_SET,
    NUM_ACTIONS,
    VEC_LEN,
    Instance,
    ShapeError,
    Source,
    World,
    check_sizes,
    default_max_steps,
)
from dpcn.argtypes import THREADS_DEFAULT

if TYPE_CHECKING:
    import torch

#: Instances cycled for a ``.map`` file without a ``.scen`` when no episode budget is
#: set; each is drawn when an episode first needs it.
ENDLESS_MAP_INSTANCES = 4096


@dataclass
class EnvConfig:
    """Settings of a batch of envs (the same names as ``dpcn-rollout``'s flags)."""

    map: str = "random:40x40:0.3"
    """random:HxW:DENSITY (exact count), random-independent:HxW:DENSITY, training, or FILE.map"""
    scen: str | None = None
    """MovingAI .scen with the starts and goals (needs map=FILE.map); first `agents` rows"""
    agents: int = 8
    """agents per env"""
    envs: int = 16
    """envs in the batch"""
    max_steps: int | None = None
    """step limit T; None: 256, 512 for maps with a side >= 100, 1024 for sides > 150"""
    fov: int = 3
    """field of view F (odd)"""
    mode: str = "test"
    """train (losers stay) or test (losers re-sample)"""
    max_rounds: int = 16
    """negotiation rounds per timestep before the fallback"""
    greedy_eps: float = 0.05
    """share of random actions in the built-in greedy policy"""
    blocking: bool = False
    """compute the block term of the reward (training only; costly)"""
    threads: int = THREADS_DEFAULT
    """worker threads of the core, 0 = one per CPU core (results do not depend on it; a
    time-budgeted LaCAM* refinement of one env runs one refiner per thread with
    `lacam_refiners` 0, and its result varies with the machine's load anyway)"""
    seed: int = 0
    """seed of instances and all randomness"""
    episodes: int | None = None
    """episode budget over all envs; None = endless (as in training)"""
    lifelong: bool = False
    """lifelong MAPF: an agent on its goal takes the next one; episodes run to max_steps"""
    guidance: str = "distance"
    """heuristic channels: distance (the paper's) or guide (along congestion-aware guide
    paths); a network runs only on the observations it was trained on"""
    dist_memory: int | None = None
    """bytes one instance's dense distance fields may take (None: the core's
    ``DIST_MEMORY_DEFAULT``, 8 GiB); past it the fields are lazy, searched on demand"""


def build_sources(cfg: EnvConfig) -> list[Source]:
    """One instance source per env, built by the core as ``dpcn-rollout`` builds it.

    A ``.map`` file without ``.scen`` gets random agents per episode: episode g draws them
    from the (cfg.seed, g) stream, exactly as the Rust binary does; the list holds
    ``cfg.episodes`` instances (``ENDLESS_MAP_INSTANCES`` when endless) and is cycled.
    """
    # Before `[src] * cfg.envs` or any instance is sized from these.
    check_sizes(cfg.envs, cfg.agents, cfg.fov)
    count = cfg.episodes if cfg.episodes is not None else ENDLESS_MAP_INSTANCES
    src = Source.build(cfg.map, cfg.scen, cfg.agents, count, cfg.seed)
    return [src] * cfg.envs


def checked_winners(result: Any, sets: ConflictSets) -> np.ndarray:
    """A winner rule's result as int32 [n], refused (ShapeError naming the set) unless it
    is an integer array of exactly n entries, each a member index of its set: a
    broadcast scalar, a float or a wrapped int64 would otherwise pick wrong winners
    silently."""
    n = sets.n
    if result is None or np.ndim(result) != 1:
        shape = "None" if result is None else f"shape {np.shape(result)}"
        raise ShapeError(f"winner rule returned {shape}; expected an integer array of {n} entries")
    w = np.asarray(result)
    if w.dtype == bool or not np.issubdtype(w.dtype, np.integer):
        raise ShapeError(f"winner rule returned dtype {w.dtype}; expected integers")
    if w.shape[0] != n:
        raise ShapeError(f"winner rule returned {w.shape[0]} winners for {n} conflict sets")
    size = (sets.members >= 0).sum(axis=1)
    bad = np.flatnonzero((w < 0) | (w >= size))
    if bad.size:
        k = int(bad[0])
        raise ShapeError(
            f"winner rule: conflict set {k} (env {int(sets.env[k])}) has {int(size[k])} "
            f"members, but its winner is {int(w[k])}"
        )
    return w.astype(np.int32)


@dataclass
class ConflictSets:
    """The decision sets of one negotiation round, flattened over envs (views, n rows).

    ``members[k]`` holds global agent ids ascending, padded with -1; a winner is a member
    index (column) in 0..number of members.
    """

    n: int
    env: np.ndarray
    """int32 [n]: env of each set"""
    members: np.ndarray
    """int32 [n, MAX_SET]: global agent ids, -1 padding"""
    kind: np.ndarray
    """int32 [n]: 0 vertex, 1 edge (swap)"""
    cell: np.ndarray
    """int32 [n]: contested flat cell (row * width + col)"""


WinnerRule = str | Callable[[ConflictSets], Any]


class DPCNEnv:
    """E envs with A agents in all, stepped in lockstep over preallocated buffers.

    Buffers (allocated once, written in place; ``step`` returns these same arrays):
    ``obs`` f32 [A, 8, F, F], ``vec`` f32 [A, V], ``probs`` f32 [A, 5], ``rewards``
    f32 [A], ``dones`` u8 [E], ``active`` u8 [E], ``goals_reached`` u32 [E] (lifelong
    MAPF: goals reached at each env's last timestep, also ``info["goals_reached"]``),
    ``env_of_agent`` i32 [A], the set
    buffers ``set_env``, ``set_members`` [A, 5], ``set_kind``, ``set_cell`` and
    ``winners``, i32 [A].
    """

    def __init__(self, config: EnvConfig | None = None, *, sources: list[Source] | None = None):
        cfg = config or EnvConfig()
        if sources is None:
            sources = build_sources(cfg)
        if cfg.max_steps is not None:
            max_steps = cfg.max_steps
        else:
            max_steps = max(default_max_steps(*(s.map_shape or (40, 40))) for s in sources)
        self.config = cfg
        self._world = World(
            sources,
            fov=cfg.fov,
            max_steps=max_steps,
            mode=cfg.mode,
            max_rounds=cfg.max_rounds,
            greedy_eps=cfg.greedy_eps,
            blocking=cfg.blocking,
            threads=cfg.threads,
            lifelong=cfg.lifelong,
            guidance=cfg.guidance,
            dist_memory=cfg.dist_memory,
        )
        w = self._world
        a, e = w.num_agents, w.num_envs
        self.num_agents, self.num_envs = a, e
        self.agent_offsets = w.agent_offsets
        self.obs = np.zeros(w.obs_shape, np.float32)
        self.vec = np.zeros((a, VEC_LEN), np.float32)
        self.probs = np.zeros((a, NUM_ACTIONS), np.float32)
        self.rewards = np.zeros(a, np.float32)
        self.dones = np.zeros(e, np.uint8)
        self.active = np.zeros(e, np.uint8)
        self.env_of_agent = np.repeat(
            np.arange(e, dtype=np.int32), np.diff(self.agent_offsets)
        ).astype(np.int32)
        self.set_env = np.zeros(a, np.int32)
        self.set_members = np.full((a, MAX_SET), -1, np.int32)
        self.set_kind = np.zeros(a, np.int32)
        self.set_cell = np.zeros(a, np.int32)
        self.winners = np.zeros(a, np.int32)
        self._positions = np.zeros((a, 2), np.int32)
        self._intentions = np.zeros(a, np.int32)
        self._goals = np.zeros((a, 2), np.int32)
        self.goals_reached = np.zeros(e, np.uint32)

    # -- torch views: made once, on first use (the env itself needs no torch) --------

    @functools.cached_property
    def obs_t(self) -> torch.Tensor:
        """``obs`` as a torch tensor sharing its memory."""
        import torch

        return torch.from_numpy(self.obs)

    @functools.cached_property
    def vec_t(self) -> torch.Tensor:
        import torch

        return torch.from_numpy(self.vec)

    @functools.cached_property
    def probs_t(self) -> torch.Tensor:
        """Write a policy's probabilities here (``probs_t.copy_(p)``) and call intend()."""
        import torch

        return torch.from_numpy(self.probs)

    @functools.cached_property
    def rewards_t(self) -> torch.Tensor:
        import torch

        return torch.from_numpy(self.rewards)

    # -- properties ----------------------------------------------------------------

    @property
    def fov(self) -> int:
        return self._world.fov

    @property
    def guidance(self) -> str:
        """What the observations' heuristic channels are computed on."""
        return self._world.guidance

    @property
    def max_steps(self) -> int:
        return self._world.max_steps

    @property
    def mode(self) -> str:
        return self._world.mode

    @property
    def threads(self) -> int:
        return self._world.threads

    @property
    def lifelong(self) -> bool:
        return self._world.lifelong

    # -- the timestep ----------------------------------------------------------------

    def reset(
        self, seed: int | None = None, first_episode: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Start episode first_episode + e in env e and observe (each episode is played
        as from a reset at 0: instance and draws are a function of the seed and its
        index). Envs past the episode budget stay inactive. Returns ``(obs, vec)``."""
        seed = self.config.seed if seed is None else seed
        self._world.reset(seed, self.config.episodes, first_episode)
        self._world.active(self.active)
        self.dones.fill(0)
        return self.observe()

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Write every agent's observation into ``obs`` and ``vec``; returns them."""
        self._world.observe(self.obs, self.vec)
        return self.obs, self.vec

    def greedy_probs(self) -> np.ndarray:
        """The built-in greedy policy's p_i, written into ``probs``."""
        self._world.greedy_probs(self.probs)
        return self.probs

    def expert_probs(self) -> np.ndarray:
        """The PIBT expert's joint move as one-hot p_i, written into ``probs``. Call once
        per timestep (it advances the expert's priorities)."""
        self._world.expert_probs(self.probs)
        return self.probs

    def teacher_probs(self, kind: str = "lacam") -> np.ndarray:
        """A teacher's joint move as one-hot p_i, written into ``probs``: ``"lacam"``
        (complete; a cached plan, re-planned only when the env left it) or ``"pibt"``."""
        self._world.teacher_probs(kind, self.probs)
        return self.probs

    def lacam_probs(self) -> np.ndarray:
        """The core's LaCAM planner's joint move as one-hot p_i (``--policy lacam``: a
        cached plan, re-planned only when the env left it), written into ``probs``."""
        self._world.teacher_probs("lacam", self.probs)
        return self.probs

    def set_lacam(self, spec: Any) -> None:
        """LaCAM's budget and options from a ``_core.PlannerSpec``, for every env."""
        self._world.set_lacam(spec)

    def lacam_log(self) -> dict[str, np.ndarray]:
        """Every LaCAM plan made since the last call, as columns (env, episode, t,
        solved, seconds, nodes, makespan, lb, status)."""
        return self._world.take_teacher_log()

    def shield_probs(self, shield: str, probs: np.ndarray) -> np.ndarray:
        """A PIBT shield (``pibt`` or ``pibt-sample``) around ``probs``: its
        collision-free joint move as one-hot p_i, written into ``probs``."""
        self._world.shield_probs(shield, probs)
        return probs

    def intend(self, probs: np.ndarray | None = None, sample: bool = True) -> None:
        """Choose intentions from ``probs`` (default: the ``probs`` buffer), sampled or
        argmax, and begin negotiation. NaN or negative probabilities raise ShapeError
        naming the agent."""
        self._world.intend(self.probs if probs is None else probs, sample)

    def conflict_sets(self) -> ConflictSets:
        """Advance negotiation to its next decision round; the sets as views (n = 0: done)."""
        n = self._world.conflict_sets(self.set_env, self.set_members, self.set_kind, self.set_cell)
        return ConflictSets(
            n, self.set_env[:n], self.set_members[:n], self.set_kind[:n], self.set_cell[:n]
        )

    def resolve(self, winners: np.ndarray) -> None:
        """Apply winners: int32 [n] member indices, one per set of the last round."""
        self._world.resolve(winners)

    def negotiate(self, winner: WinnerRule = "max-id") -> int:
        """Negotiate to the end: conflict_sets -> winners -> resolve, round by round.

        ``winner`` is a fixed rule name (max-id, hr, random: the core's own winners, so
        results equal the Rust-only path) or a callable mapping ``ConflictSets`` to n
        member indices (e.g. PNSE). Returns the number of decision rounds.
        """
        if isinstance(winner, str):
            # One core call, same result as the rounds below with the core's winners.
            return self._world.negotiate(winner)
        rounds = 0
        while True:
            sets = self.conflict_sets()
            if sets.n == 0:
                return rounds
            w = self.winners[: sets.n]
            w[...] = checked_winners(winner(sets), sets)
            self._world.resolve(w)
            rounds += 1

    def step(
        self, compute_rewards: bool = True, observe: bool = True, autoreset: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Execute the negotiated joint move of every active env.

        Returns ``(obs, vec, rewards, dones, info)``, the env's own buffers. ``dones[e]``
        is 1 when env e's episode ended at this step (solved or step limit). Such envs
        reset at once (gym's same-step autoreset): the observation returned for them is
        the first of their next episode. An env whose next episode lies past the episode
        budget goes inactive (``info["active"][e] == 0``) and keeps its last observation.
        With ``compute_rewards=False`` the ``rewards`` buffer is left as it was; with
        ``autoreset=False`` an env whose episode ended stays at its last state (the
        observation is its final one) until ``reset``.
        ``info["episodes"]``: dicts of the episodes finished at this step.
        """
        self._world.step(self.rewards if compute_rewards else None, self.dones, autoreset)
        if observe:
            self._world.observe(self.obs, self.vec)
        return self._finish()

    def step_fused(
        self,
        probs: np.ndarray | None = None,
        winner: str = "max-id",
        sample: bool = True,
        compute_rewards: bool = True,
        observe: bool = True,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """intend + negotiate (fixed rule) + step + observe in one core call; returns as
        ``step`` does and gives the same results as those calls in that order.
        ``observe=False`` leaves ``obs`` and ``vec`` as they were (for policies that
        read neither)."""
        self._world.step_fused(
            self.probs if probs is None else probs,
            sample,
            winner,
            self.rewards if compute_rewards else None,
            self.dones,
            self.obs,
            self.vec,
            True,
            observe,
        )
        return self._finish()

    def step_builtin(
        self,
        policy: str = "greedy",
        winner: str = "max-id",
        sample: bool = True,
        steps: int = 64,
        observe: bool = True,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Up to ``steps`` timesteps of a built-in policy (greedy, expert, random, lacam)
        and a fixed rule in one core call, each env going on by itself with auto-reset
        (the same episodes as ``steps`` rounds of the policy's probs and ``step_fused``):
        headless rollouts at the engine's speed, with no per-timestep call from Python.
        No rewards are computed (the episode records' ``reward`` is 0). Returns
        ``(obs, vec, dones, info)``: ``dones[e]`` counts env e's finished episodes;
        ``info["steps"]``: the timesteps executed over all envs."""
        o = (self.obs, self.vec) if observe else (None, None)
        n = self._world.step_builtin(policy, winner, sample, steps, self.dones, *o)
        obs, vec, _, dones, info = self._finish()
        info["steps"] = n
        return obs, vec, dones, info

    def step_native(
        self, planner: Any, observe: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One whole DPCN timestep in Rust by ``planner`` (a ``_core.NativePlanner``:
        observations, intention network, negotiation with PNSE, execution, auto-reset);
        returns as ``step`` does (``rewards`` untouched)."""
        planner.step(self._world, self.dones)
        if observe:
            self._world.observe(self.obs, self.vec)
        return self._finish()

    def _finish(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        self._world.active(self.active)
        self._world.goals_reached(self.goals_reached)
        info = {
            "episodes": self.take_episodes(),
            "active": self.active,
            "goals_reached": self.goals_reached,
        }
        return self.obs, self.vec, self.rewards, self.dones, info

    def reset_seconds(self) -> float:
        """Seconds all envs spent loading episodes since ``reset``, auto-resets included
        (summed over envs)."""
        return self._world.reset_seconds()

    def take_episodes(self) -> list[dict[str, Any]]:
        """Episodes finished since the last call, as dicts (ordered by episode index)."""
        if not self._world.finished_count():
            # Most timesteps end no episode: skip building 13 empty columns.
            return []
        cols = self._world.take_episodes()
        keys = list(cols)
        return [
            dict(zip(keys, row, strict=True))
            for row in zip(*(cols[k].tolist() for k in keys), strict=True)
        ]

    # -- inspection and export ---------------------------------------------------------

    def intentions(self) -> np.ndarray:
        """int32 [A]: every agent's current proposal (0..4) in the negotiation under way
        (a buffer reused by each call)."""
        self._world.intentions(self._intentions)
        return self._intentions

    def positions(self) -> np.ndarray:
        """int32 [A, 2]: every agent's (row, col) now (a buffer reused by each call)."""
        self._world.positions(self._positions)
        return self._positions

    def goals(self) -> np.ndarray:
        """int32 [A, 2]: every agent's goal (row, col) (a buffer reused by each call)."""
        self._world.goals(self._goals)
        return self._goals

    def instance(self, env_index: int) -> Instance:
        """The instance env ``env_index`` is solving now."""
        return self._world.instance(env_index)

    def export(self, env_index: int, directory: str | Path) -> tuple[Path, Path]:
        """Write env ``env_index``'s current instance as MovingAI ``.map`` + ``.scen``."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        map_path, scen_path = out / f"env{env_index}.map", out / f"env{env_index}.scen"
        self.instance(env_index).write(str(map_path), str(scen_path))
        return map_path, scen_path

    def __repr__(self) -> str:
        return f"DPCNEnv({self.config!r})"

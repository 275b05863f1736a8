"""Private compiled engine of dpcn (Rust, PyO3). Use :mod:`dpcn` instead.

Shapes: A = ``World.num_agents`` (agents of all envs), E = ``World.num_envs``,
F = fov, V = ``VEC_LEN``, n = the count returned by the last ``World.conflict_sets``.
Buffers are NumPy arrays with exactly the dtype and shape given, C-contiguous, and
writeable when the engine writes into them; anything else raises before the engine
runs: ``TypeError`` (not an ndarray, wrong dtype), ``ValueError`` (not C-contiguous,
read-only, two buffers sharing memory), ``ShapeError`` (wrong shape). No copies are
made. Every call releases the GIL.
"""

from os import PathLike
from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "DpcnError",
    "MapFormatError",
    "ConfigError",
    "ShapeError",
    "InfeasibleError",
    "CallOrderError",
    "World",
    "Instance",
    "Source",
    "read_map",
    "read_pogema_maps",
    "read_pogema_spec",
    "NativeIntention",
    "NativePnse",
    "NativePlanner",
    "PlannerSpec",
    "default_winner",
    "PLANNER_DEFAULTS",
    "ENGINES",
    "ENGINE_HELP",
    "check_sizes",
    "_debug_panic",
    "watch_interrupts",
    "OBS_CHANNELS",
    "DIST_MEMORY_DEFAULT",
    "VEC_LEN",
    "NUM_ACTIONS",
    "MAX_SET",
    "EPISODE_FIELDS",
    "SUMMARY_FIELDS",
    "OBS_CHANNEL_NAMES",
    "VEC_FIELD_NAMES",
    "ACTION_DELTAS",
    "default_max_steps",
    "WINNER_RULES",
    "FIXED_WINNER_RULES",
    "WINNER_HELP",
    "MODES",
    "MODE_HELP",
    "GUIDANCE",
    "GUIDANCE_HELP",
    "SHIELDS",
    "SHIELD_HELP",
    "SHIELD_TIES",
    "SHIELD_TIES_HELP",
    "__version__",
]

OBS_CHANNELS: int
"""Observation channels (8)."""
DIST_MEMORY_DEFAULT: int
"""Bytes one instance's dense distance fields may take by default (8 GiB): agents x
cells x 5 bytes above it get lazy fields (a resumable search per goal) instead."""
VEC_LEN: int
"""Length V of the vector v_i per agent."""
NUM_ACTIONS: int
"""Actions: 0 stay, 1 up, 2 down, 3 left, 4 right."""
MAX_SET: int
"""Most members of a conflict set (5)."""
EPISODE_FIELDS: list[str]
"""Columns of ``World.take_episodes``, in order (the core's episode record)."""
OBS_CHANNEL_NAMES: list[str]
"""Observation channels in buffer order: agents, own_goal, other_goals, obstacles,
heuristic_up, heuristic_down, heuristic_left, heuristic_right."""
VEC_FIELD_NAMES: list[str]
"""Fields of v_i in buffer order (``goal_dir_row`` ... ``on_goal``; ``goal_bfs`` is the
shortest-path distance / (height + width))."""
ACTION_DELTAS: list[tuple[int, int]]
"""(row, col) offset of each action: stay, up, down, left, right."""

def default_max_steps(height: int, width: int) -> int:
    """The paper's step limit T: 256, 512 from 100 cells a side, 1024 above 150."""

WINNER_RULES: list[str]
"""Every winner rule (``pnse``, ``max-id``, ``hr``, ``random``): the core's one list,
read by the CLI choices, the result schema and help texts."""
FIXED_WINNER_RULES: list[str]
"""The rules the core decides alone (all but ``pnse``)."""
WINNER_HELP: dict[str, str]
"""One help line per winner rule."""
MODES: list[str]
"""Negotiation modes (``train``: losers stay; ``test``: losers re-sample)."""
MODE_HELP: dict[str, str]
"""One help line per mode."""
GUIDANCE: list[str]
"""What the heuristic channels 4..7 are computed on (``distance``: the paper's, one step
closer by shortest path; ``guide``: along each agent's congestion-aware guide path): an
option of the intention network, which runs only on the observations it was trained on."""
GUIDANCE_HELP: dict[str, str]
"""One help line per guidance."""
SHIELDS: list[str]
"""Shields of the native planner (``none``, ``pibt``, ``pibt-sample``, ``lacam``): the
core's one list, read by every ``--shield`` choice."""
SHIELD_HELP: dict[str, str]
"""One help line per shield."""
SHIELD_TIES: list[str]
"""How the PIBT shields break ties of equal priority (``distance``: the initial distance
to the goal, PIBT's own; ``pnse``: PNSE's winner probability within the conflict sets the
agents' most likely intentions would form): the core's one list, read by every
``--shield-ties`` choice."""
SHIELD_TIES_HELP: dict[str, str]
"""One help line per tie-break."""
PLANNER_DEFAULTS: dict[str, Any]
"""The core's default of every ``PlannerSpec`` field (the full DPCN), by field name."""
ENGINES: list[str]
"""Who runs a learned policy (``auto``, ``torch``, ``native``)."""
ENGINE_HELP: dict[str, str]
"""One help line per engine."""

def default_winner(policy: str) -> str:
    """The winner rule a policy gets when none is named: ``pnse`` for the intention
    network (``learned``, ``checkpoint:PATH``), ``max-id`` otherwise."""

SUMMARY_FIELDS: list[str]
"""Summary keys (the eval names: ``sr``, ``el``, ``tm``, ``rounds_per_step``, ...) that
``dpcn-rollout --json``, ``dpcn rollout --json`` and ``dpcn eval`` report; ``dpcn eval``
adds ``et``."""
__version__: str

_Path = str | PathLike[str]

class DpcnError(Exception):
    """Base class of every error raised by dpcn's engine; a Rust panic raises it
    directly ("internal error (Rust panic): ...")."""

class MapFormatError(DpcnError, ValueError):
    """A malformed .map/.scen file or ASCII map; the message names file:line."""

class ConfigError(DpcnError, ValueError):
    """An impossible configuration (even fov, more agents than free cells, ...)."""

class ShapeError(DpcnError, ValueError):
    """A buffer of the wrong shape, or a bad value inside one (NaN, winner out of range)."""

class InfeasibleError(DpcnError, ValueError):
    """A joint plan that breaks a MAPF rule."""

class CallOrderError(DpcnError, RuntimeError):
    """A call made out of order (step() before intend(), ...); the message says what to
    call first."""

@final
class Instance:
    """One MAPF problem: a map, one start and one goal per agent ((row, col) cells)."""

    @staticmethod
    def from_files(map_path: _Path, scen_path: _Path, agents: int | None = None) -> Instance:
        """Read a MovingAI ``.map`` and the first ``agents`` rows (None: all) of a ``.scen``.
        A ``UserWarning`` says so when the scenario names another map file.

        Raises:
            MapFormatError: a malformed file (the message names file:line).
            FileNotFoundError: a missing file. OSError: another I/O failure.
        """
    @staticmethod
    def from_lorr(path: _Path, agents: int | None = None) -> Instance:
        """A League of Robot Runners problem (its JSON and the map, agents and tasks
        files it names): the first ``agents`` starts (None: its ``teamSize``), each
        agent's goal the first errand of its tasks under round-robin assignment (agent
        i: tasks i, i+N, ...), leading errands another agent already has as its goal
        skipped. Map characters: ``.`` ``E`` ``S`` free, ``@`` ``T`` blocked.

        Raises:
            MapFormatError: a malformed file (file:line). ConfigError: too few starts or
            tasks. FileNotFoundError, OSError: as ``from_files``.
        """
    @staticmethod
    def random(
        height: int,
        width: int,
        density: float,
        agents: int,
        seed: int,
        index: int,
        placement: str = "exact",
    ) -> Instance:
        """Random instance number ``index``: a pure function of all arguments.

        ``placement`` "exact" places round(density x cells) obstacles, "independent"
        blocks each cell with probability ``density``; then free space is connected.

        Raises:
            ConfigError: impossible settings (density outside [0, 1), too many agents).
        """
    @staticmethod
    def from_arrays(
        blocked: npt.ArrayLike, starts: npt.ArrayLike, goals: npt.ArrayLike
    ) -> Instance:
        """An instance from arrays: ``blocked`` bool/uint8 [H, W] (True = obstacle),
        ``starts`` and ``goals`` int [N, 2] of (row, col).

        Raises:
            ShapeError: a row outside the map or arrays of the wrong shape; a start or
                goal on an obstacle, or shared by two agents (names the agent).
            ConfigError: no agents, or a different number of starts and goals.
        """
    @property
    def height(self) -> int: ...
    @property
    def width(self) -> int: ...
    @property
    def agents(self) -> int: ...
    @property
    def density(self) -> float:
        """Share of blocked cells (after connecting free space)."""
    @property
    def blocked(self) -> npt.NDArray[np.bool_]:
        """bool [H, W] copy; True = obstacle."""
    @property
    def starts(self) -> npt.NDArray[np.int32]:
        """int32 [N, 2] copy of (row, col)."""
    @property
    def goals(self) -> npt.NDArray[np.int32]:
        """int32 [N, 2] copy of (row, col)."""
    def distances(self) -> npt.NDArray[np.int64]:
        """int64 [N]: every agent's 4-connected BFS distance from start to goal (-1 where
        unreachable). Max: the makespan lower bound; sum: the sum-of-costs lower bound."""
    def validate_solution(self, paths: npt.ArrayLike, check_goals: bool = True) -> None:
        """Check a joint plan against this instance: ``paths`` int [T+1, N, 2] of
        (row, col), timestep 0 first, agents in instance order. Starts must match, every
        move goes to a free 4-neighbour or stays, no two agents share a cell or swap, and
        (``check_goals``) every agent ends on its goal.

        Raises:
            InfeasibleError: the first violation, naming the agent(s) and the timestep.
            ShapeError: ``paths`` is not of shape (T+1, N, 2).
        """
    def to_map(self) -> str:
        """The map as MovingAI ``.map`` text."""
    def to_scen(self, map_file: str) -> str:
        """The agents as MovingAI ``.scen`` text naming ``map_file`` (x = col, y = row;
        the length column is the 4-connected BFS distance)."""
    def write(self, map_path: _Path, scen_path: _Path) -> None:
        """Write both files; the ``.scen`` names the map by its file name.

        Raises:
            OSError: the files cannot be written.
        """

@final
class Source:
    """Where the instances of one env come from; episode g of an env is instance
    ``source.instance(seed, g)``."""

    @staticmethod
    def random(
        height: int, width: int, density: float, agents: int, placement: str = "exact"
    ) -> Source:
        """Random maps (see ``Instance.random``). Raises ConfigError for impossible settings."""
    @staticmethod
    def training(agents: int) -> Source:
        """The training sampler: sizes {10, 25, 40}, triangular density, independent
        placement. Raises ConfigError when ``agents`` cannot fit."""
    @staticmethod
    def instances(instances: list[Instance]) -> Source:
        """A fixed list, cycled. Raises ConfigError (empty list, differing agent counts)."""
    @staticmethod
    def sequenced(
        instances: list[Instance], sequences: list[list[list[tuple[int, int]]]]
    ) -> Source:
        """A fixed list, cycled, with every agent's goal sequence for lifelong MAPF:
        ``sequences[k][i]`` is agent i's goals (row, col) in instance k, starting with its
        goal and cycled past the end. Raises ConfigError naming the instance, agent and
        goal of a bad cell."""
    def lifelong_goals(
        self, paths: npt.ArrayLike, seed: int, episode: int = 0
    ) -> list[npt.NDArray[np.int64]]:
        """The goals a lifelong plan of this source's episode ``episode`` (world seed
        ``seed``) reaches, handed out as the world hands them out (the episode's goal
        sequences, or drawn from (seed, episode, agent, k)): per agent int64 [K, 3] of
        (timestep, row, col). ``paths``: (T+1, N, 2) of (row, col), starts first.
        Raises ShapeError for another shape, ConfigError as ``instance``."""
    @staticmethod
    def lorr(path: _Path, agents: int | None = None) -> Source:
        """A League of Robot Runners problem for lifelong MAPF: ``Instance.from_lorr``'s
        instance with every agent's goal sequence, the errands of its round-robin tasks
        in order. Raises as ``Instance.from_lorr``."""
    @staticmethod
    def build(map: str, scen: str | None, agents: int, count: int, seed: int) -> Source:
        """The source of a run as the CLIs name it: a spec or a ``.map`` file, with an
        optional ``.scen``; a ``.map`` without ``.scen`` gets ``count`` instances with
        random agents from ``seed`` (as ``dpcn-rollout``). Raises ConfigError,
        MapFormatError, OSError."""
    @staticmethod
    def parse(spec: str, agents: int) -> Source:
        """``random:HxW:DENSITY``, ``random-independent:HxW:DENSITY``, ``training``,
        ``training-mixed``, ``training-structured`` or ``training-small``.

        Raises:
            ConfigError: an unknown or malformed spec, impossible settings.
        """
    @staticmethod
    def from_map(map_path: _Path, agents: int, count: int, seed: int) -> Source:
        """``count`` instances on a ``.map`` file, instance g with random agents drawn from
        the (seed, g) stream, as ``dpcn-rollout --map FILE.map`` without ``--scen``.

        Raises:
            MapFormatError, FileNotFoundError, OSError: as ``Instance.from_files``.
            ConfigError: more agents than the largest connected region holds.
        """
    def instance(self, seed: int, index: int) -> Instance:
        """Instance number ``index``: a pure function of (source, seed, index)."""
    @property
    def agents(self) -> int:
        """Agents per instance."""
    @property
    def map_shape(self) -> tuple[int, int] | None:
        """(height, width) of the maps; None for the training sampler (sizes vary)."""

@final
class World:
    """E envs (one per source) stepped in lockstep; all buffers belong to the caller.

    One timestep: ``greedy_probs`` (or a network) -> ``intend`` -> (``conflict_sets`` ->
    winners -> ``resolve``)* or ``negotiate`` -> ``step`` -> ``observe``; or
    ``step_fused`` for all of it with a fixed winner rule.

    Raises (constructor):
        ConfigError: even or zero fov, max_steps or max_rounds 0, greedy_eps outside
            [0, 1], unknown mode, no sources, a bad thread count.
    """

    def __new__(
        cls,
        sources: list[Source],
        fov: int = 3,
        max_steps: int = 256,
        mode: str = "test",
        max_rounds: int = 16,
        greedy_eps: float = 0.05,
        blocking: bool = False,
        threads: int = 0,
        lifelong: bool = False,
        guidance: str = "distance",
        dist_memory: int | None = None,
    ) -> World: ...
    def reset(self, seed: int, episodes: int | None = None, first: int = 0) -> None:
        """Start global episode first + e in env e; ``episodes`` bounds the episode
        indices over all envs (None: endless); envs at or past it stay inactive. Env e
        then runs episodes first+e, first+e+E, ... (each as a reset at 0 plays it).
        Raises ConfigError when an instance cannot be generated."""
    def observe(self, obs: npt.NDArray[np.float32], vec: npt.NDArray[np.float32]) -> None:
        """Write observations: ``obs`` f32 [A, 8, F, F], ``vec`` f32 [A, V]."""
    def greedy_probs(self, probs: npt.NDArray[np.float32]) -> None:
        """Write the built-in greedy policy's p_i into ``probs`` f32 [A, 5]."""
    def expert_probs(self, probs: npt.NDArray[np.float32]) -> None:
        """Write the PIBT expert's joint move as one-hot p_i into ``probs`` f32 [A, 5].
        Call once per timestep: it advances the expert's priorities."""
    def teacher_probs(self, kind: str, probs: npt.NDArray[np.float32]) -> None:
        """Write a teacher's joint move as one-hot p_i into ``probs`` f32 [A, 5]: ``pibt``
        (as ``expert_probs``) or ``lacam`` (the next step of a cached LaCAM plan from the
        current positions; a deviation re-plans). Raises ConfigError for other names."""
    def set_teacher_budget(
        self, max_nodes: int, max_seconds: float, per_episode: bool = False
    ) -> None:
        """The LaCAM teacher's budget, every env (0 = no limit; the default is
        ``PLANNER_DEFAULTS``' ``lacam_nodes`` and ``lacam_seconds``). ``per_episode``:
        the budget of all the searches of an episode together (re-plans included); once a
        search finds nothing the agents stay and the episode ends unsolved. Off: per
        search, PIBT steps after a failed one (the training teacher). Raises
        ``ConfigError`` for seconds that are not finite and >= 0, or both limits 0 (no
        budget at all)."""
    def set_lacam(self, spec: PlannerSpec) -> None:
        """LaCAM's budget (per episode) and options from ``spec`` (``--policy lacam``),
        every env."""
    def set_teacher_options(
        self,
        swap: bool = True,
        refine: bool = False,
        scatter: bool = True,
        pibt_runs: int | None = None,
        iterative_refinement: bool = True,
        refiners: int | None = None,
    ) -> None:
        """How the LaCAM teacher searches, every env: ``swap``: PIBT with the swap
        operation as the generator (the default); ``refine``: LaCAM* refinement, keep
        searching after the first solution within the budget and follow the plan of
        lowest sum of costs found (a function of the seed only under a node budget);
        ``scatter``: the space-utilization paths PIBT prefers (the default);
        ``pibt_runs``: PIBT runs per successor, the lowest-cost configuration kept
        (None: the default, 3; at most 1000, else ``ConfigError``);
        ``iterative_refinement``: with ``refine``, groups of agents re-planned around the
        others' paths beside LaCAM* (the default); ``refiners``: with ``refine``,
        independent refiners side by side, the best plan kept (None: the default, 0,
        one per thread in a world of one env, else 1; at most 256)."""
    def shield_probs(self, shield: str, probs: npt.NDArray[np.float32]) -> None:
        """A PIBT shield (``pibt`` or ``pibt-sample``): ``probs`` f32 [A, 5] holds the
        policy's p_i and is overwritten with the shield's collision-free joint move as
        one-hot p_i (candidates sorted by p_i, or sampled without replacement)."""
    def take_teacher_log(self) -> dict[str, Any]:
        """Every LaCAM plan made since the last call, as columns: env, episode, t,
        solved, status, seconds, nodes, makespan, lb (max BFS distance to the goals),
        first_solution_s and first_solution_soc (the search's first plan: seconds from
        its start, sum of costs), final_solution_s and final_solution_soc (the plan
        returned: the first, or the best that LaCAM* refinement found)."""
    def intend(self, probs: npt.NDArray[np.float32], sample: bool) -> None:
        """Choose intentions from ``probs`` f32 [A, 5] (sampled, or argmax) and begin
        negotiation in every active env.

        Raises:
            ShapeError: a NaN, negative or all-zero row (names the agent index).
        """
    def conflict_sets(
        self,
        env: npt.NDArray[np.int32],
        members: npt.NDArray[np.int32],
        kind: npt.NDArray[np.int32],
        cell: npt.NDArray[np.int32],
    ) -> int:
        """Advance negotiation to its next decision round and write the n sets into the
        first n rows: ``env`` i32 [A], ``members`` i32 [A, 5] (global agent ids ascending,
        -1 padding), ``kind`` i32 [A] (0 vertex, 1 edge), ``cell`` i32 [A] (flat cell).
        Returns n; 0 means negotiation is over in every env."""
    def builtin_winners(self, rule: str, out: npt.NDArray[np.int32]) -> None:
        """Winners of the pending n sets by ``rule`` (max-id, hr, random) into ``out``
        i32 [n], as member indices. Raises ConfigError for pnse or an unknown rule."""
    def resolve(self, winners: npt.NDArray[np.int32]) -> None:
        """Apply ``winners`` i32 [n] (member index per pending set).

        Raises:
            ShapeError: a winner outside its set's members (names ``winners`` and the set).
        """
    def negotiate(self, rule: str) -> int:
        """The whole negotiation with a fixed rule in every active env; returns the
        decision rounds of the env that needed most (what driving it round by round
        takes)."""
    def step(
        self,
        rewards: npt.NDArray[np.float32] | None,
        dones: npt.NDArray[np.uint8],
        autoreset: bool = True,
    ) -> None:
        """Execute every active env's joint move. ``rewards`` f32 [A] (None: not
        computed), ``dones`` u8 [E] set to 1 where the episode ended. With ``autoreset``
        such envs start their next episode at once, or go inactive past the budget.

        Raises:
            ShapeError: negotiation is unfinished in some env.
        """
    def step_fused(
        self,
        probs: npt.NDArray[np.float32],
        sample: bool,
        rule: str,
        rewards: npt.NDArray[np.float32] | None,
        dones: npt.NDArray[np.uint8],
        obs: npt.NDArray[np.float32],
        vec: npt.NDArray[np.float32],
        autoreset: bool = True,
        observe: bool = True,
    ) -> None:
        """``intend`` + ``negotiate(rule)`` + ``step`` + ``observe`` (active envs) in one
        parallel pass; same results as those calls. Shapes as there. ``observe=False``
        leaves ``obs`` and ``vec`` as they were (for policies that read neither)."""
    def step_builtin(
        self,
        policy: str,
        rule: str,
        sample: bool,
        steps: int,
        dones: npt.NDArray[np.uint8],
        obs: npt.NDArray[np.float32] | None = None,
        vec: npt.NDArray[np.float32] | None = None,
    ) -> int:
        """Up to ``steps`` timesteps per active env of a built-in ``policy`` (greedy,
        expert, random, lacam) with the fixed ``rule``, in one parallel pass: each env
        goes on by itself, with auto-reset and (given ``obs`` and ``vec``) the next
        observation after every timestep. Same episodes as ``steps`` lockstep rounds of
        the policy's probs + ``step_fused`` (no rewards: records' ``reward`` is 0).
        ``dones`` u8 [E]: episodes each env finished in this call. Returns the timesteps
        executed over all envs."""
    def finished_count(self) -> int:
        """How many episodes ``take_episodes`` would return now (cheap)."""
    def take_episodes(self) -> dict[str, npt.NDArray[np.generic]]:
        """Episodes finished since the last call, ordered by episode, as columns:
        env i32, episode i64, agents i32, solved bool, on_goal i64 (agents on their
        goals at the end), steps i32, moves i64,
        collisions i64, conflict_sets i64, decisions i64, rounds i64, resamples i64,
        fallbacks i64, reward f64."""
    def intentions(self, out: npt.NDArray[np.int32]) -> None:
        """Every agent's current proposal in the negotiation (action 0..4) into ``out``
        i32 [A]: its intention, or what it re-sampled or was stopped to."""
    def positions(self, out: npt.NDArray[np.int32]) -> None:
        """Every agent's (row, col) into ``out`` i32 [A, 2]."""
    def goals(self, out: npt.NDArray[np.int32]) -> None:
        """Every agent's goal (row, col) into ``out`` i32 [A, 2]."""
    def reset_seconds(self) -> float:
        """Seconds all envs spent loading episodes since ``reset`` (auto-resets included;
        summed over envs, so with several threads it exceeds the wall time they took)."""
    def goals_reached(self, out: npt.NDArray[np.uint32]) -> None:
        """Lifelong MAPF: the goals each env's agents reached at its last executed
        timestep, into ``out`` u32 [E] (0 in one-shot episodes)."""
    @property
    def lifelong(self) -> bool:
        """Lifelong MAPF: a new goal on every arrival, episodes run to ``max_steps``."""
    @property
    def guidance(self) -> str:
        """What the observations' heuristic channels are computed on (``GUIDANCE``)."""
    def active(self, out: npt.NDArray[np.uint8]) -> None:
        """1 for each env still running episodes, into ``out`` u8 [E]."""
    def instance(self, env: int) -> Instance:
        """The instance env ``env`` is solving now. Raises IndexError."""
    def dist_stats(self, env: int) -> dict[str, Any]:
        """The distance fields of env ``env``'s episode: ``lazy`` (True when the dense
        fields would exceed ``dist_memory``), ``fields`` (distinct goals), ``expanded``
        (cells the lazy searches closed; 0 when dense), ``bytes`` (held now). Raises
        IndexError."""
    def start_distances(self, env: int) -> npt.NDArray[np.int64]:
        """int64 [N]: each agent's distance from its start to its first goal in env
        ``env``'s episode, read from its distance fields when the episode started (-1:
        unreachable); the terms of the makespan and sum-of-costs lower bounds. Raises
        IndexError."""
    @property
    def dist_memory(self) -> int:
        """Bytes one instance's dense distance fields may take (``dist_memory``, default
        ``DIST_MEMORY_DEFAULT``); past it they are lazy: searched on demand per goal."""
    @property
    def num_envs(self) -> int: ...
    @property
    def num_agents(self) -> int: ...
    @property
    def agent_offsets(self) -> npt.NDArray[np.int64]:
        """i64 [E + 1]: env e owns agents agent_offsets[e]:agent_offsets[e + 1]."""
    @property
    def fov(self) -> int: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def mode(self) -> str: ...
    @property
    def threads(self) -> int: ...
    @property
    def obs_shape(self) -> tuple[int, int, int, int]:
        """(A, 8, F, F)."""

@final
class NativeIntention:
    """The intention network from a ``.safetensors`` file (``dpcn export-weights``),
    run in Rust. Raises ConfigError (wrong kind, sizes, unsupported encoder) or OSError."""

    def __new__(cls, path: str) -> NativeIntention: ...
    def forward(
        self,
        obs: npt.NDArray[np.float32],
        vec: npt.NDArray[np.float32],
        h: npt.NDArray[np.float32],
        c: npt.NDArray[np.float32],
        msg: npt.NDArray[np.float32],
        logits: npt.NDArray[np.float32],
        hidden: npt.NDArray[np.float32],
    ) -> None:
        """One timestep for the n agents of one env: obs f32 [n, 8, F, F], vec f32
        [n, V]; h, c f32 [n, lstm] and msg f32 [n, msg_dim] updated in place; logits f32
        [n, 5] and hidden (c_i) f32 [n, lstm] written."""
    def forward_world(
        self,
        world: World,
        obs: npt.NDArray[np.float32],
        vec: npt.NDArray[np.float32],
        h: npt.NDArray[np.float32],
        c: npt.NDArray[np.float32],
        msg: npt.NDArray[np.float32],
        logits: npt.NDArray[np.float32],
        value: npt.NDArray[np.float32],
        hidden: npt.NDArray[np.float32],
    ) -> None:
        """One timestep for every env of ``world`` (stage-1 collection), envs in
        parallel on its threads, attention within each env; on the global agent axis A:
        obs f32 [A, 8, F, F], vec f32 [A, V] in; h, c f32 [A, lstm], msg f32
        [A, msg_dim] updated in place; logits f32 [A, 5], value f32 [A], hidden f32
        [A, lstm] written."""
    def set_weights(self, tensors: dict[str, npt.NDArray[np.float32]]) -> None:
        """Replace the weights by a torch state dict as float32 arrays (same names and
        shapes as the file; the architecture stays the file's). ConfigError when a tensor
        is missing or misshapen."""
    @property
    def lstm(self) -> int: ...
    @property
    def msg_dim(self) -> int: ...
    @property
    def fov(self) -> int: ...

@final
class NativePnse:
    """PNSE from a ``.safetensors`` file, run in Rust."""

    def __new__(cls, path: str) -> NativePnse: ...
    def scores(
        self,
        hidden: npt.NDArray[np.float32],
        intention: npt.NDArray[np.int32],
        dist: npt.NDArray[np.float32],
        size: npt.NDArray[np.int32],
        kind: npt.NDArray[np.int32],
        out: npt.NDArray[np.float32],
    ) -> None:
        """Member scores of S sets into ``out`` f32 [S, 5] (-inf on padding): hidden f32
        [S, 5, H], intention i32 [S, 5], dist f32 [S, 5] (v_i[3]), size i32 [S] (2..5),
        kind i32 [S] (0 vertex, 1 edge). Raises ConfigError for a bad size, kind or
        intention."""

@final
class NativePlanner:
    """The whole DPCN planner in Rust: observations, intention network, negotiation
    with PNSE (or a fixed rule) between rounds, execution and auto-reset."""

    def __new__(cls, spec: PlannerSpec, intention: str, pnse: str | None = None) -> NativePlanner:
        """The planner ``spec`` names, with the intention network from ``intention`` and
        PNSE from ``pnse`` (``.safetensors``; read only where the spec needs it).

        Raises:
            ConfigError: PNSE needed but not given, weights that do not fit each other.
        """
    @property
    def spec(self) -> PlannerSpec:
        """The planner this engine runs."""
    def take_shield_log(self) -> dict[str, Any]:
        """Every plan of the LaCAM shield since the last call, as columns: the columns
        of ``World.take_teacher_log`` for the plan followed (env, episode, t, solved: it
        reaches the goals, status, seconds and nodes of every search, makespan, lb, and
        the first and final solution's seconds and sum of costs: the trajectory followed,
        once every search ran), then
        net_solved (the network-ranked search found a plan within the step limit),
        net_chosen (the env follows it, not the reference: LaCAM alone played to the step
        limit), net_nodes, reference_searches, reference_solved, reference_steps,
        reference_moves (the reference's EL and TM)."""
    def step(self, world: World, dones: npt.NDArray[np.uint8]) -> None:
        """One timestep of every env of ``world``; ``dones`` u8 [E] written."""

@final
class PlannerSpec:
    """The whole planner of a run, parsed and checked by the core once: any
    combination that cannot run is refused here, naming its flag."""

    def __new__(
        cls,
        *,
        policy: str | None = None,
        winner: str | None = None,
        pnse: str | None = None,
        shield: str | None = None,
        shield_ties: str | None = None,
        lacam_seconds: float | None = None,
        lacam_nodes: int | None = None,
        lacam_refine: bool | None = None,
        lacam_swap: bool | None = None,
        lacam_scatter: bool | None = None,
        lacam_pibt_runs: int | None = None,
        lacam_iterative_refinement: bool | None = None,
        lacam_refiners: int | None = None,
        sample: bool | None = None,
        engine: str | None = None,
    ) -> PlannerSpec:
        """Each field by name; ``None`` or absent: the core's default (``winner``: the
        policy's, see ``default_winner``).

        Raises:
            ConfigError: an unknown field or value, or a combination that cannot run.
        """
    @property
    def name(self) -> str:
        """A short name for tables and plan headers, e.g. ``learned+pnse+shield-lacam``."""
    @property
    def needs_pnse(self) -> bool:
        """PNSE weights are read (the winner or the shields' tie-break)."""
    @property
    def needs_native(self) -> bool:
        """Only the native engine runs it (the LaCAM shield, PNSE ties, native)."""
    def to_dict(self) -> dict[str, Any]:
        """Every field by name: the ``planner`` object of result files."""

def read_map(path: _Path) -> tuple[int, int, npt.NDArray[np.bool_]]:
    """Read a ``.map`` file: (height, width, blocked bool [H, W]).

    Raises:
        MapFormatError, FileNotFoundError, OSError.
    """

def read_pogema_maps(
    path: _Path,
) -> list[tuple[str, npt.NDArray[np.bool_], npt.NDArray[np.int32], npt.NDArray[np.int32], bool]]:
    """Read a POGEMA ``maps.yaml``: per map, in file order, (name, blocked bool [H, W],
    start cells int32 [K, 2], goal cells int32 [L, 2], has_markers). Cells are (row, col),
    row-major: the ``.``/``@`` cells (starts) and ``.``/``$`` cells (goals); has_markers
    is True when the map has ``@``, ``$`` or ``!``.

    Raises:
        MapFormatError, FileNotFoundError, OSError.
    """

def read_pogema_spec(path: _Path) -> dict[str, Any]:
    """Read a POGEMA ``NN-*-mapf.yaml`` or ``NN-*-lmapf.yaml``: ``map_names``,
    ``agents``, ``horizon``, ``seeds``, ``on_target``, ``collision_system`` and
    ``scenarios`` (dicts ``name``, ``map_name``, ``seed``, ``line``, ``starts``/``goals``
    int64 [K, 2] (row, col), and ``sequences``: in a lifelong file every agent's goal
    sequence, int64 [L, 2] each, else empty).

    Raises:
        MapFormatError, FileNotFoundError, OSError.
    """

def check_sizes(envs: int, agents: int, fov: int) -> None:
    """Refuse a world too large to allocate before anything is sized from it: at most
    65536 envs, 2**20 agents over all envs, an odd fov up to 63, and 2**28 floats of
    observations.

    Raises:
        ConfigError: naming the value and the limit.
    """

def _debug_panic() -> None:
    """Panic inside a core call (tests: a panic raises DpcnError, Python survives)."""

def watch_interrupts(fd: int) -> None:
    """Take the read end ``fd`` of the pipe given to ``signal.set_wakeup_fd`` and watch
    it from a thread: a SIGINT or SIGTERM byte stops every running search of the core at
    once (as if its time budget ended), and the core call then raises what Python's
    handler raises (KeyboardInterrupt). The thread ends when the write end is closed
    (``dpcn.cli.searches_stop_on_signals`` does all this). Unix only; elsewhere nothing
    is watched. Raises ``ValueError`` for a negative ``fd``."""

"""The POGEMA benchmark's MAPF instances (Skrynnik et al., "POGEMA: A Benchmark Platform
for Cooperative Multi-Agent Pathfinding", ICLR 2025) as `dpcn eval` suites.

Four families, each a folder of the benchmark directory (`--maps DIR`, else
`$DPCN_POGEMA`, else `../shared/pogema-benchmark` beside the repository or the working
directory): `01-random`, `02-mazes`, `03-warehouse`, `04-movingai`, with `maps.yaml`
(named ASCII maps) and `NN-*-mapf.yaml` (maps x agent counts, horizon, seeds, and a
`scenarios:` block). The core reads both files (`_core.read_pogema_maps`,
`read_pogema_spec`); this module builds the instances as POGEMA 1.4.0 does:

- Coordinates: POGEMA's `x, y` are (row, column) of the map as written; its padding by
  the observation radius is added after placement and removed here, so cells are the
  core's (row, col) of the unpadded map.
- Maps without `@`/`$`/`!` markers (random, mazes, movingai): POGEMA's generator places
  N agents from the map's seed (0); its first N agents do not depend on N (each connected
  component has at most one start waiting for its goal), so the scenario at the largest
  count, written in `scenarios:`, holds every cell: N agents are its first N.
- Maps with markers (the warehouse): starts are drawn from the `.`/`@` cells and goals
  from the `.`/`$` cells, both in row-major order, by one NumPy `default_rng(seed)`
  shuffle of the starts and then of the goals; N agents are the first N. In lifelong
  MAPF each next goal is drawn on arrival from the agent's own generator over the
  shuffled goal cells (`drawn_sequences`). The warehouse's `scenarios:` blocks are not
  what the published results were run on (under them, published throughputs exceed
  what shortest paths allow), so they are not read.
- Lifelong files on the other maps: each agent's start and whole goal sequence are read
  from the `scenarios:` block (POGEMA draws them from the map's connected regions, and
  the block holds those draws).
- Success (`on_target: nothing`): all agents on their goals at the same timestep within
  the horizon (`max_episode_steps`); agents stay where they are on arrival and may move
  on. The horizon is the step limit T.

POGEMA's counts, for per-instance records (`pogema_counts`): CSR = solved; ISR = agents on
their goals at the end / N; an agent's cost is the timestep of its last arrival on its
goal (at least 1), or the horizon when it is off its goal at the end; an agent that
leaves its goal at the very last timestep keeps its last arrival, as POGEMA's metric
does. SoC is the sum and makespan the maximum of the costs.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from dpcn.eval import EvalError

POGEMA_ENV = "DPCN_POGEMA"
DOWNLOAD_HINT = (
    "run `dpcn maps get pogema` (it writes where the suites look), or get the POGEMA "
    "benchmark's files yourself (github.com/Cognitive-AI-Systems/pogema-benchmark, "
    "algorithms/experiments/) and pass --maps DIR or set DPCN_POGEMA"
)


@dataclass(frozen=True)
class Family:
    """One POGEMA map family: its folder, agent ladder, horizon, and largest map."""

    name: str
    folder: str
    agents: tuple[int, ...]
    horizon: int
    height: int  # the largest map of the family (random and mazes vary, 17-21 a side)
    width: int
    lifelong: bool = False  # `-lmapf.yaml` (on_target: restart), else `-mapf.yaml`

    @property
    def spec_file(self) -> str:
        return f"{self.folder}-{'lmapf' if self.lifelong else 'mapf'}.yaml"

    @property
    def published_dir(self) -> str:
        return "published-lifelong" if self.lifelong else "published"

    @property
    def on_target(self) -> str:
        return "restart" if self.lifelong else "nothing"


#: The four families and their published evaluation grids (checked against the
#: `-mapf.yaml` when the instances are built).
FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("random", "01-random", (8, 16, 24, 32, 48, 64), 128, 21, 21),
        Family("mazes", "02-mazes", (8, 16, 24, 32, 48, 64), 128, 21, 21),
        Family("warehouse", "03-warehouse", (32, 64, 96, 128, 160, 192), 128, 33, 46),
        Family("movingai", "04-movingai", (64, 128, 192, 256), 256, 64, 64),
    )
}
#: Lifelong MAPF (`-lmapf.yaml`): the same maps and agent ladders, their own horizons.
LIFELONG_FAMILIES: dict[str, Family] = {
    f.name: replace(f, horizon=h, lifelong=True)
    for f, h in zip(
        FAMILIES.values(),
        (256, 128, 256, 256),
        strict=True,
    )
}
INSTANCES = 128  # maps (or seeds) per family and agent count
LIFELONG_KIND = "pogema-lifelong"  # the kind of a lifelong setting (`pogema` for MAPF)


def families(lifelong: bool) -> dict[str, Family]:
    return LIFELONG_FAMILIES if lifelong else FAMILIES


def default_dir() -> Path | None:
    """`$DPCN_POGEMA`, else `../shared/pogema-benchmark` beside the repository or cwd,
    else where `dpcn maps get pogema` writes by default."""
    from dpcn.maps import find_dir

    return find_dir("pogema", POGEMA_ENV)


def resolve_dir(maps: str | os.PathLike[str] | None) -> Path:
    from dpcn.maps import default_dir as download_dir

    path = Path(maps) if maps is not None else default_dir()
    if path is None:
        raise EvalError(
            "no POGEMA benchmark directory: none given with --maps, $DPCN_POGEMA is unset "
            "and neither ../shared/pogema-benchmark nor the download folder "
            f"{download_dir('pogema')} exists; {DOWNLOAD_HINT}"
        )
    if not path.is_dir():
        raise EvalError(f"POGEMA benchmark directory {str(path)!r} does not exist; {DOWNLOAD_HINT}")
    return path


@dataclass(frozen=True)
class PogemaCase:
    """One instance: the POGEMA map name and seed, the map, and its starts and goals."""

    map_name: str
    seed: int
    blocked: np.ndarray  # bool [H, W]
    starts: np.ndarray  # int64 [N, 2] (row, col)
    goals: np.ndarray
    sequences: list[np.ndarray] | None = None  # lifelong: int64 [L, 2] per agent, goal first


@dataclass(frozen=True)
class LoadedFamily:
    family: Family
    maps: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, bool]]
    spec: dict[str, Any]
    spec_path: Path

    def keys(self) -> list[tuple[str, int]]:
        """(map_name, seed) of every instance, in the grid's order (maps, then seeds)."""
        return [(m, int(s)) for m in self.spec["map_names"] for s in self.spec["seeds"]]


@lru_cache(maxsize=8)
def _load(root: str, family: str, lifelong: bool) -> LoadedFamily:
    from dpcn import _core

    fam = families(lifelong)[family]
    folder = Path(root) / fam.folder
    maps_path, spec_path = folder / "maps.yaml", folder / fam.spec_file
    for p in (maps_path, spec_path):
        if not p.is_file():
            raise EvalError(f"missing POGEMA file {str(p)!r}; {DOWNLOAD_HINT}")
    try:
        maps = {m[0]: m[1:] for m in _core.read_pogema_maps(maps_path)}
        spec = _core.read_pogema_spec(spec_path)
    except (_core.DpcnError, OSError) as e:
        raise EvalError(str(e)) from e
    where = str(spec_path)
    if tuple(spec["agents"]) != fam.agents or spec["horizon"] != fam.horizon:
        raise EvalError(
            f"{where}: environment.num_agents {spec['agents']} / max_episode_steps "
            f"{spec['horizon']}: the {family} suite expects {list(fam.agents)} / {fam.horizon}"
        )
    if spec["on_target"] != fam.on_target:
        raise EvalError(
            f"{where}: environment.on_target {spec['on_target']!r}: the "
            f"{'lifelong ' if lifelong else ''}{family} suite expects {fam.on_target!r}"
        )
    missing = [m for m in spec["map_names"] if m not in maps]
    if missing:
        raise EvalError(f"{where}: environment.map_name {missing[0]!r} is not in {maps_path}")
    n = len(spec["map_names"]) * len(spec["seeds"])
    if n != INSTANCES:
        raise EvalError(f"{where}: {n} maps x seeds, the {family} suite expects {INSTANCES}")
    if family != "warehouse":
        # A marked cell would switch the map to drawn starts and goals, ignoring the
        # `scenarios:` block (only the warehouse's maps have marks).
        marked = [m for m in spec["map_names"] if maps[m][3]]
        if marked:
            raise EvalError(
                f"{maps_path}: map {marked[0]!r} has @, $ or ! cells, which only the "
                f"warehouse's maps have; the {family} family's instances come from the "
                "scenarios: block"
            )
    check_files_pinned(root, maps_path, spec_path)
    return LoadedFamily(fam, maps, spec, spec_path)


def check_files_pinned(root: str | Path, *paths: Path) -> None:
    """Every benchmark file a POGEMA evaluation reads has the pinned SHA-256
    (`dpcn/benchmark_files.json`, what `dpcn maps check pogema` checks); EvalError
    naming an edited one. Checked after the files are read, so a malformed file gets its
    own error first."""
    from dpcn.maps import check_pinned

    for p in paths:
        try:
            check_pinned("pogema", Path(root), p)
        except ValueError as e:
            raise EvalError(str(e)) from None


def load_family(
    family: str, maps: str | os.PathLike[str] | None = None, lifelong: bool = False
) -> LoadedFamily:
    if family not in FAMILIES:
        raise EvalError(f"unknown POGEMA family {family!r}; families: {', '.join(FAMILIES)}")
    return _load(str(resolve_dir(maps).resolve()), family, lifelong)


def setting_family(setting: Any, maps: str | os.PathLike[str] | None = None) -> LoadedFamily:
    """The family a POGEMA setting (kind `pogema` or `pogema-lifelong`) reads."""
    return load_family(setting.map, maps, lifelong=setting.kind == LIFELONG_KIND)


def case(loaded: LoadedFamily, map_name: str, seed: int, agents: int) -> PogemaCase:
    """The instance (map_name, seed) at `agents` agents, as POGEMA builds it."""
    blocked, start_cells, goal_cells, marked = loaded.maps[map_name]
    where = str(loaded.spec_path)
    if marked:
        if len(start_cells) < agents or len(goal_cells) < agents:
            raise EvalError(
                f"map {map_name!r}: {len(start_cells)} start and {len(goal_cells)} goal cells "
                f"for {agents} agents"
            )
        # POGEMA shuffles lists of (row, col) tuples with one generator: starts, then goals.
        rng = np.random.default_rng(seed)
        starts = [tuple(c) for c in start_cells.tolist()]
        goals = [tuple(c) for c in goal_cells.tolist()]
        rng.shuffle(starts)
        rng.shuffle(goals)
        s = np.asarray(starts[:agents], np.int64)
        g = np.asarray(goals[:agents], np.int64)
        if loaded.family.lifelong:
            seqs = drawn_sequences(np.asarray(goals, np.int64), s, g, seed, loaded.family.horizon)
            return PogemaCase(map_name, seed, blocked, s, g, seqs)
        return PogemaCase(map_name, seed, blocked, s, g)
    found = [
        sc
        for sc in loaded.spec["scenarios"]
        if sc["map_name"] == map_name and int(sc["seed"]) == seed
    ]
    if len(found) != 1:
        raise EvalError(
            f"{where}: scenarios: {len(found)} scenarios for map {map_name!r} seed {seed} "
            "(expected exactly one)"
        )
    sc = found[0]
    if len(sc["starts"]) < agents:
        raise EvalError(
            f"{where}:{sc['line']}: scenarios.{sc['name']}: {len(sc['starts'])} agents, "
            f"fewer than {agents}"
        )
    s, g = np.asarray(sc["starts"][:agents]), np.asarray(sc["goals"][:agents])
    if loaded.family.lifelong:
        seqs = [np.asarray(q) for q in sc["sequences"][:agents]]
        return PogemaCase(map_name, seed, blocked, s, g, seqs)
    return PogemaCase(map_name, seed, blocked, s, g)


OBS_RADIUS = 5  # POGEMA's default `obs_radius`; the benchmark's files do not set it


def drawn_sequences(
    targets: np.ndarray, starts: np.ndarray, goals: np.ndarray, seed: int, horizon: int
) -> list[np.ndarray]:
    """Each agent's goal sequence on a map with `$` goal cells, as POGEMA's lifelong env
    hands them out when no sequences are given: agent i draws from its own generator
    (seeded from `default_rng(seed)`, one seed per agent) uniformly over the shuffled
    goal cells `targets`, redrawing a cell equal to its padded position, which POGEMA
    compares with unpadded cells (so it is a cell `OBS_RADIUS` down and right of the
    goal just reached). The sequence goes on until no agent could exhaust it within the
    horizon (each goal costs at least one timestep and its Manhattan distance) and
    past POGEMA's own cut (Manhattan sum at the horizon), so it holds POGEMA's sequence
    as a prefix."""
    n = len(starts)
    seeds = np.random.default_rng(seed).integers(np.iinfo(np.int32).max, size=n)
    out = []
    for i in range(n):
        rng = np.random.default_rng(seeds[i])
        cur = (int(goals[i][0]), int(goals[i][1]))
        seq = [cur]
        manhattan = abs(int(starts[i][0]) - cur[0]) + abs(int(starts[i][1]) - cur[1])
        steps = max(1, manhattan)
        while manhattan < horizon or steps <= horizon:
            padded = (cur[0] + OBS_RADIUS, cur[1] + OBS_RADIUS)
            new = tuple(rng.choice(targets, 1)[0])
            while new == padded:
                new = tuple(rng.choice(targets, 1)[0])
            nxt = (int(new[0]), int(new[1]))
            d = abs(nxt[0] - cur[0]) + abs(nxt[1] - cur[1])
            manhattan += d
            steps += max(1, d)
            seq.append(nxt)
            cur = nxt
        out.append(np.asarray(seq, np.int64))
    return out


def find_instance(
    map_name: str, seed: int, agents: int, lifelong: bool, maps: str | os.PathLike[str] | None
) -> tuple[str, str, int] | None:
    """(suite, setting, index) of the benchmark instance (map_name, seed) at `agents`
    agents, e.g. ("pogema-mazes", "mazes_64a", 107); None where no family of the
    benchmark folder `maps` (None: the default one; absent: None) has it."""
    if maps is None and default_dir() is None:
        return None
    for name, fam in families(lifelong).items():
        if agents not in fam.agents:
            continue
        loaded = load_family(name, maps, lifelong)
        if map_name not in loaded.maps:
            continue
        keys = loaded.keys()
        if (map_name, seed) in keys:
            suite = f"pogema-lifelong-{name}" if lifelong else f"pogema-{name}"
            return suite, f"{name}_{agents}a", keys.index((map_name, seed))
    return None


def cases(setting: Any, maps: str | os.PathLike[str] | None = None) -> list[PogemaCase]:
    """The first `setting.instances` instances of a POGEMA setting."""
    loaded = setting_family(setting, maps)
    return [case(loaded, m, s, setting.agents) for m, s in loaded.keys()[: setting.instances]]


def build_instances(setting: Any, maps: str | os.PathLike[str] | None = None) -> list[Any]:
    return build_source(setting, maps)[0]


def build_source(setting: Any, maps: str | os.PathLike[str] | None = None) -> tuple[list[Any], Any]:
    """The instances of a POGEMA setting and the core source that plays them: for
    lifelong MAPF `Source.sequenced` with every agent's goal sequence from the file."""
    from dpcn import _core

    out, seqs = [], []
    for c in cases(setting, maps):
        try:
            out.append(_core.Instance.from_arrays(c.blocked, c.starts, c.goals))
        except _core.DpcnError as e:
            raise EvalError(f"POGEMA map {c.map_name!r} seed {c.seed}: {e}") from e
        if c.sequences is not None:
            # the binding takes (row, col) tuples; this runs once per setting
            seqs.append([list(map(tuple, q.tolist())) for q in c.sequences])
    try:
        if setting.kind == LIFELONG_KIND:
            return out, _core.Source.sequenced(out, seqs)
        return out, _core.Source.instances(out)
    except _core.DpcnError as e:
        raise EvalError(f"{setting_family(setting, maps).spec_path}: {e}") from e


def pogema_cut(start: np.ndarray, seq: np.ndarray, horizon: int) -> np.ndarray:
    """The prefix of a goal sequence that POGEMA's own sequence writer
    (`get_lifelong_targets_xy`) stops at: the first goals whose Manhattan legs from the
    start sum to at least the horizon."""
    legs = np.abs(np.diff(np.vstack([start, seq]), axis=0)).sum(axis=1).cumsum()
    return seq[: int(np.searchsorted(legs, horizon, side="left")) + 1]


def digest(c: PogemaCase, horizon: int | None = None) -> str:
    """sha256 of an instance's map, starts and goals (the committed digest's entries);
    for lifelong MAPF (`horizon` given) each agent's goal sequence to POGEMA's cut too."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(c.blocked, np.uint8).tobytes())
    h.update(np.asarray(c.blocked.shape, np.int64).tobytes())
    h.update(np.ascontiguousarray(c.starts, np.int64).tobytes())
    h.update(np.ascontiguousarray(c.goals, np.int64).tobytes())
    if horizon is not None and c.sequences is not None:
        for start, q in zip(c.starts, c.sequences, strict=True):
            cut = np.ascontiguousarray(pogema_cut(start, q, horizon), np.int64)
            h.update(np.asarray([len(cut)], np.int64).tobytes())
            h.update(cut.tobytes())
    return h.hexdigest()


def family_digests(
    family: str, maps: str | os.PathLike[str] | None = None, lifelong: bool = False
) -> dict[str, str]:
    """`{"<family>_<N>a": sha256 over its instances' digests in order}` for a family."""
    loaded = load_family(family, maps, lifelong)
    horizon = loaded.family.horizon if lifelong else None
    out = {}
    for a in loaded.family.agents:
        h = hashlib.sha256()
        for m, s in loaded.keys():
            h.update(digest(case(loaded, m, s, a), horizon).encode())
        out[f"{family}_{a}a"] = h.hexdigest()
    return out


def add_instance_fields(
    setting: Any,
    per_instance: list[dict[str, Any]],
    costs: np.ndarray | None,
    maps: str | os.PathLike[str] | None = None,
) -> None:
    """Per instance: the POGEMA `map_name` and `seed`; for MAPF `isr`, and `soc` and
    `makespan` as POGEMA counts them (every instance, solved or not; `costs` from the
    runner); for lifelong MAPF `throughput`, goals reached per timestep (POGEMA's
    `avg_throughput`: goals over `max_episode_steps`, which every episode runs)."""
    loaded = setting_family(setting, maps)
    keys = loaded.keys()
    for r in per_instance:
        g = r["index"]
        r["map_name"], r["seed"] = keys[g]
        if loaded.family.lifelong:
            r["throughput"] = r["goals_reached"] / max(r["steps"], 1)
            continue
        r["isr"] = r["on_goal"] / r["agents"]
        if costs is not None:
            r["soc"], r["makespan"] = int(costs[g][0]), int(costs[g][1])


def setting_fields(
    setting: Any, per_instance: list[dict[str, Any]], maps: str | os.PathLike[str] | None = None
) -> dict[str, Any]:
    """A POGEMA setting's means over all its instances, as POGEMA's tables average them
    (MAPF: `isr`, `pogema_soc`, `pogema_makespan`), and the `published` block."""
    from dpcn.eval.published import lifelong_block, published_block

    loaded = setting_family(setting, maps)
    if loaded.family.lifelong:
        return {
            "family": setting.map,
            "published": lifelong_block(setting, per_instance, resolve_dir(maps), loaded),
        }

    def mean(key: str) -> float | None:
        vals = [float(r[key]) for r in per_instance if r.get(key) is not None]
        return float(np.mean(vals)) if vals else None

    return {
        "family": setting.map,
        "isr": mean("isr"),
        "pogema_soc": mean("soc"),
        "pogema_makespan": mean("makespan"),
        "published": published_block(setting, per_instance, resolve_dir(maps), loaded),
    }

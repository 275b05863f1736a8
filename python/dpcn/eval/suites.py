"""Evaluation suites as data (appendix D, docs/design.md, conventions "Evaluation instances").

Every instance is a pure function of (suite, setting, index, seed): the core seed of a
setting is the first 8 bytes (little endian) of sha256(f"{suite}/{setting}/{seed}"),
and instance i is `Instance.random(..., seed=core_seed, index=i, placement="exact")`.
The same core seed seeds the world, so the intention sampling, re-sampling and
`random` winners of instance i are fixed too (they are a function of (core_seed, i)).

Benchmark settings read `<map>.map` and `<map>-random-<i+1>.scen` (first k rows; the
`-even-` scenario of that number when no `-random-` one exists) from the MovingAI MAPF
benchmark directory (`--maps DIR`, else `$DPCN_MAPS`, else `../shared/mapf-benchmark`
next to the repository or the working directory); any map of that directory works.

POGEMA settings (`pogema-random`, `-mazes`, `-warehouse`, `-movingai`; `mazes_64a`; and
lifelong MAPF `pogema-lifelong-random`, ... with the same setting names) read
the POGEMA benchmark's files (`--maps DIR`, else `$DPCN_POGEMA`, else
`../shared/pogema-benchmark`) as `dpcn.eval.pogema` describes.

Settings of kind `files` (`dpcn eval --map FILE.map --scen GLOB --agents A,B`) name their
files directly: one instance per scen file, in natural order.
"""

from __future__ import annotations

import glob
import hashlib
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from dpcn.eval import EvalError

MAPS_ENV = "DPCN_MAPS"
DOWNLOAD_HINT = (
    "run `dpcn maps get movingai` (it writes where the suites look), or download the MovingAI "
    "MAPF benchmark (https://movingai.com/benchmarks/mapf/index.html): the map files "
    "(mapf-map.zip) and the random scenarios (mapf-scen-random.zip) of room-32-32-4, "
    "ht_chantry and warehouse-10-20-10-2-2, unpacked flat into one directory (<map>.map and "
    "<map>-random-1..25.scen), then pass --maps DIR or set DPCN_MAPS"
)


@dataclass(frozen=True)
class Setting:
    """One row of a suite: a map, an agent count, a step limit, a number of instances."""

    name: str
    kind: str  # "random" (generated maps), "benchmark" or "files" (MovingAI .map + .scen),
    # "pogema" (the POGEMA benchmark; map = the family), "pogema-lifelong" (its
    # lifelong MAPF instances: a new goal on every arrival, episodes run to T)
    map: str  # "random-30x30" or the benchmark map name
    agents: int
    height: int
    width: int
    density: float | None  # requested obstacle share (random); None: read from the map
    max_steps: int  # T
    instances: int
    map_path: str | None = None  # kind "files": the .map file
    scens: tuple[str, ...] = ()  # kind "files": one .scen file per instance
    scen_type: str = "random"  # benchmark: "random" or "even" scenarios

    def describe(self) -> dict[str, Any]:
        return {
            "setting": self.name,
            "kind": self.kind,
            "map": self.map,
            "agents": self.agents,
            "height": self.height,
            "width": self.width,
            "density": self.density,
            "max_steps": self.max_steps,
            "instances": self.instances,
        }


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    settings: tuple[Setting, ...]

    @property
    def lifelong(self) -> bool:
        """A lifelong MAPF suite (its settings are all lifelong)."""
        return any(s.kind == "pogema-lifelong" for s in self.settings)

    def setting(self, name: str) -> Setting:
        for s in self.settings:
            if s.name == name:
                return s
        raise EvalError(
            f"suite {self.name!r} has no setting {name!r}; "
            f"settings: {', '.join(s.name for s in self.settings)}"
        )


def random_setting(agents: int, size: int, density: float, instances: int) -> Setting:
    t = 512 if size >= 100 else 256
    return Setting(
        name=f"{agents}a_{size}x{size}_d{round(density * 100):02d}",
        kind="random",
        map=f"random-{size}x{size}",
        agents=agents,
        height=size,
        width=size,
        density=density,
        max_steps=t,
        instances=instances,
    )


# Benchmark maps: (name, height, width, T, agent ladder). Ladders go up to and past the
# paper's largest solved team (Fig. D3: room 200, chantry 600, warehouse 850).
BENCHMARK_MAPS: tuple[tuple[str, int, int, int, tuple[int, ...]], ...] = (
    ("room-32-32-4", 32, 32, 256, (50, 100, 150, 200, 250)),
    ("ht_chantry", 141, 162, 1024, (100, 200, 300, 400, 500, 600, 700)),
    ("warehouse-10-20-10-2-2", 84, 170, 1024, (150, 250, 350, 450, 550, 650, 750, 850, 950)),
)
BENCHMARK_SCENS = 25
POGEMA_INSTANCES = 128  # dpcn.eval.pogema.INSTANCES


def benchmark_setting(map_name: str, h: int, w: int, t: int, agents: int) -> Setting:
    return Setting(
        name=f"{map_name}_{agents}a",
        kind="benchmark",
        map=map_name,
        agents=agents,
        height=h,
        width=w,
        density=None,
        max_steps=t,
        instances=BENCHMARK_SCENS,
    )


DENSITIES = (0.0, 0.15, 0.30)


def pogema_setting(family: str, agents: int, lifelong: bool = False) -> Setting:
    """`mazes_64a`: the 128 instances of a POGEMA family at one agent count, with the
    published horizon as T (`dpcn.eval.pogema` builds them as POGEMA does); `lifelong`:
    those of its `-lmapf.yaml`, kind `pogema-lifelong`."""
    from dpcn.eval.pogema import INSTANCES, LIFELONG_KIND, families

    f = families(lifelong)[family]
    return Setting(
        name=f"{family}_{agents}a",
        kind=LIFELONG_KIND if lifelong else "pogema",
        map=family,
        agents=agents,
        height=f.height,
        width=f.width,
        density=None,
        max_steps=f.horizon,
        instances=INSTANCES,
    )


def pogema_suites() -> tuple[Suite, ...]:
    from dpcn.eval.pogema import FAMILIES, INSTANCES, LIFELONG_FAMILIES

    mapf = tuple(
        Suite(
            f"pogema-{f.name}",
            f"POGEMA benchmark (ICLR 2025), MAPF mode, {f.name} maps: {INSTANCES} instances "
            f"per agent count {'/'.join(map(str, f.agents))}, T={f.horizon}, with the "
            "published results (LaCAM, MAPF-GPT, SCRIMP, DCC, EPH) side by side",
            tuple(pogema_setting(f.name, a) for a in f.agents),
        )
        for f in FAMILIES.values()
    )
    lifelong = tuple(
        Suite(
            f"pogema-lifelong-{f.name}",
            f"POGEMA benchmark, lifelong MAPF, {f.name} maps: {INSTANCES} instances per "
            f"agent count {'/'.join(map(str, f.agents))}, T={f.horizon}, throughput beside "
            "the published results (Follower, RHCR, MATS-LP, ASwitcher, LSwitcher)",
            tuple(pogema_setting(f.name, a, lifelong=True) for a in f.agents),
        )
        for f in LIFELONG_FAMILIES.values()
    )
    return mapf + lifelong


SUITES: dict[str, Suite] = {
    s.name: s
    for s in (
        Suite(
            "paper-random",
            "Tables D2/D3, Figs. D1/D2: 32 agents 30x30; 64 and 128 agents 40x40; 256 agents "
            "100x100; 0/15/30% obstacles; 200 instances; T=256 (512 at 100x100)",
            tuple(
                random_setting(a, size, d, 200)
                for a, size in ((32, 30), (64, 40), (128, 40), (256, 100))
                for d in DENSITIES
            ),
        ),
        Suite(
            "benchmark",
            "Fig. D3: MovingAI room-32-32-4 (T=256), ht_chantry and warehouse-10-20-10-2-2 "
            "(T=1024), 25 random scenarios each, agent ladders past the paper's",
            tuple(
                benchmark_setting(m, h, w, t, a)
                for m, h, w, t, ladder in BENCHMARK_MAPS
                for a in ladder
            ),
        ),
        Suite(
            "ablation",
            "Fig. D4: 40x40 at 30% obstacles, 8/16/32/64/128 agents, 200 instances",
            tuple(random_setting(a, 40, 0.30, 200) for a in (8, 16, 32, 64, 128)),
        ),
        Suite(
            "quick",
            "small default (seconds with greedy on 2 cores): 16 agents 20x20 at "
            "0/15/30% obstacles, 20 instances each, T=256",
            tuple(random_setting(16, 20, d, 20) for d in DENSITIES),
        ),
        *pogema_suites(),
    )
}


def get_suite(name: str) -> Suite:
    try:
        return SUITES[name]
    except KeyError:
        raise EvalError(f"unknown suite {name!r}; suites: {', '.join(SUITES)}") from None


def select_settings(
    suite: Suite,
    settings: list[str] | None = None,
    instances: int | None = None,
    max_steps: int | None = None,
) -> list[Setting]:
    """The settings to run, in suite order, with the `--settings`, `--instances` and
    `--max-steps` filters.

    `instances` replaces each setting's count (benchmark settings are capped at their 25
    scenario files, POGEMA settings at their 128 instances); `max_steps` each setting's T
    (the instances stay the same: they are a function of the setting's name, index and
    seed)."""
    if settings:
        wanted = [suite.setting(n).name for n in settings]  # raises on unknown names
        chosen = [s for s in suite.settings if s.name in wanted]
    else:
        chosen = list(suite.settings)
    if instances is not None:
        if instances < 1:
            raise EvalError(f"--instances must be at least 1, got {instances}")
        cap = {
            "benchmark": BENCHMARK_SCENS,
            "pogema": POGEMA_INSTANCES,
            "pogema-lifelong": POGEMA_INSTANCES,
        }
        chosen = [replace(s, instances=min(instances, cap.get(s.kind, instances))) for s in chosen]
    if max_steps is not None:
        if max_steps < 1:
            raise EvalError(f"--max-steps must be at least 1, got {max_steps}")
        chosen = [replace(s, max_steps=max_steps) for s in chosen]
    return chosen


def parse_settings(spec: str | None) -> list[str] | None:
    if not spec:
        return None
    return [p.strip() for p in spec.split(",") if p.strip()]


def core_seed(suite: str, setting: str, seed: int) -> int:
    """The 64-bit core seed of (suite, setting, seed): stable across runs and machines."""
    digest = hashlib.sha256(f"{suite}/{setting}/{seed}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def default_maps_dir() -> Path | None:
    """`$DPCN_MAPS`, else `../shared/mapf-benchmark` beside the repository or the cwd,
    else where `dpcn maps get movingai` writes by default."""
    from dpcn.maps import find_dir

    return find_dir("movingai", MAPS_ENV)


def resolve_maps_dir(maps: str | os.PathLike[str] | None) -> Path:
    from dpcn.maps import default_dir as download_dir

    path = Path(maps) if maps is not None else default_maps_dir()
    if path is None:
        raise EvalError(
            "no benchmark map directory: none given with --maps, $DPCN_MAPS is unset and "
            "neither ../shared/mapf-benchmark nor the download folder "
            f"{download_dir('movingai')} exists; {DOWNLOAD_HINT}"
        )
    if not path.is_dir():
        raise EvalError(f"benchmark map directory {str(path)!r} does not exist; {DOWNLOAD_HINT}")
    return path


def benchmark_files(setting: Setting, maps_dir: Path, index: int) -> tuple[Path, Path]:
    map_path = maps_dir / f"{setting.map}.map"
    scen_path = maps_dir / f"{setting.map}-{setting.scen_type}-{index + 1}.scen"
    if not scen_path.is_file():
        for other in ("random", "even"):
            cand = maps_dir / f"{setting.map}-{other}-{index + 1}.scen"
            if cand.is_file():
                scen_path = cand
                break
    for p in (map_path, scen_path):
        if not p.is_file():
            raise EvalError(f"missing benchmark file {str(p)!r}; {DOWNLOAD_HINT}")
    return map_path, scen_path


def build_instances(
    suite: str, setting: Setting, seed: int, maps: str | os.PathLike[str] | None = None
) -> list[Any]:
    """Instances 0..setting.instances-1 of `setting` (a list of `dpcn._core.Instance`)."""
    from dpcn import _core

    if setting.kind == "random":
        s = core_seed(suite, setting.name, seed)
        return [
            _core.Instance.random(
                setting.height,
                setting.width,
                setting.density,
                setting.agents,
                seed=s,
                index=i,
                placement="exact",
            )
            for i in range(setting.instances)
        ]
    if setting.kind in ("pogema", "pogema-lifelong"):
        from dpcn.eval.pogema import build_instances as pogema_instances

        return pogema_instances(setting, maps)
    files = instance_files(setting, maps)
    if files is not None:
        return [_core.Instance.from_files(str(m), str(s), setting.agents) for m, s in files]
    raise EvalError(f"setting {setting.name!r} has unknown kind {setting.kind!r}")


def instance_files(
    setting: Setting, maps: str | os.PathLike[str] | None = None
) -> list[tuple[Path, Path]] | None:
    """(.map, .scen) of each instance of a benchmark or files setting; None for random."""
    if setting.kind == "benchmark":
        maps_dir = resolve_maps_dir(maps)
        return [benchmark_files(setting, maps_dir, i) for i in range(setting.instances)]
    if setting.kind == "files":
        assert setting.map_path is not None
        return [(Path(setting.map_path), Path(s)) for s in setting.scens[: setting.instances]]
    return None


def natural_key(text: str) -> list[Any]:
    """Sort key putting `x-2.scen` before `x-10.scen`."""
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", text)]


def expand_scens(pattern: str) -> list[str]:
    """A .scen file or a glob (expanded here, so quote it), in natural order."""
    if any(ch in pattern for ch in "*?["):
        found = sorted(glob.glob(os.path.expanduser(pattern)), key=natural_key)
        if not found:
            raise EvalError(f"--scen {pattern!r} matches no file")
        return found
    if not Path(pattern).is_file():
        raise EvalError(f"--scen {pattern!r}: no such file")
    return [pattern]


def parse_agents(spec: str) -> list[int]:
    """`25,50,100` -> [25, 50, 100]."""
    try:
        out = [int(p) for p in spec.split(",") if p.strip()]
    except ValueError:
        raise EvalError(f"--agents {spec!r}: expected a comma list of integers") from None
    if not out or min(out) < 1 or max(out) > 2**32 - 1:
        raise EvalError(f"--agents {spec[:60]!r}: expected agent counts in 1..4294967295")
    return out


def files_settings(
    map_path: str, scen_pattern: str, agents: list[int], max_steps: int | None = None
) -> list[Setting]:
    """One setting per agent count on a .map file, one instance per matching .scen file
    (`dpcn eval --map FILE.map --scen 'DIR/name-*.scen' --agents 25,50`). T defaults to
    the paper's rule (256 below 100 a side, 512 from 100, 1024 above 150)."""
    from dpcn import _core
    from dpcn.env import default_max_steps

    if not Path(map_path).is_file():
        raise EvalError(f"--map {map_path!r}: no such file")
    scens = tuple(expand_scens(scen_pattern))
    h, w, _ = _core.read_map(map_path)
    t = max_steps if max_steps is not None else default_max_steps(h, w)
    if t < 1:
        raise EvalError(f"--max-steps must be at least 1, got {t}")
    name = Path(map_path).stem
    return [
        Setting(
            name=f"{name}_{a}a",
            kind="files",
            map=name,
            agents=a,
            height=h,
            width=w,
            density=None,
            max_steps=t,
            instances=len(scens),
            map_path=str(map_path),
            scens=scens,
        )
        for a in agents
    ]

"""Solution files in LaCAM3's result-file format, and the solution metrics.

A solution is the joint plan of one instance: ``paths`` int [T+1, N, 2] of (row, col),
timestep 0 (the starts) first, agents in scen order. The file is LaCAM3's ``result.txt``
layout, so its visualizer and scripts read ours and we read theirs::

    agents=30
    map_file=room-32-32-4.map
    solver=dpcn
    solved=1
    soc=812
    soc_lb=790
    makespan=41
    makespan_lb=38
    sum_of_loss=801
    sum_of_loss_lb=790
    comp_time=512
    seed=0
    starts=(x,y),(x,y),...
    goals=(x,y),(x,y),...
    solution=
    0:(x,y),(x,y),...
    1:(x,y),(x,y),...

x is the column and y the row (MovingAI's convention); pairs end with a comma.
``comp_time`` is in milliseconds. Header keys we do not know are kept as strings (LaCAM3
appends its planner's own lines there), so a round trip loses nothing.

Metrics follow LaCAM3's definitions: makespan = T; an agent's cost is the first
timestep from which it stays on its goal (soc sums them); sum_of_loss counts the
timesteps at which an agent is not resting on its goal.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dpcn import DpcnError

#: Header keys in the order LaCAM3 writes them.
HEADER_KEYS = (
    "agents",
    "map_file",
    "solver",
    "solved",
    "soc",
    "soc_lb",
    "makespan",
    "makespan_lb",
    "sum_of_loss",
    "sum_of_loss_lb",
    "comp_time",
    "seed",
)
_PAIR = re.compile(r"\(\s*(-?\d+)\s*,\s*(-?\d+)\s*\)")


class SolutionFormatError(DpcnError, ValueError):
    """A malformed solution file; the message names file:line."""


@dataclass
class Solution:
    """One instance's joint plan and the header of its file."""

    paths: np.ndarray
    """int32 [T+1, N, 2] of (row, col); T+1 = 0 when the solver found nothing"""
    header: dict[str, Any] = field(default_factory=dict)
    """every header key of the file (values as written: str, int where numeric)"""

    @property
    def agents(self) -> int:
        return int(self.paths.shape[1]) if self.paths.ndim == 3 else 0

    @property
    def makespan(self) -> int:
        return max(int(self.paths.shape[0]) - 1, 0)


def at_goal(paths: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """bool [T+1, N]: agent i on its goal at timestep t."""
    return np.all(paths == np.asarray(goals)[None, :, :], axis=-1)


def costs(paths: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """int64 [N]: each agent's cost, the first timestep from which it stays on its goal
    (T+1 - length of the trailing run at goal; T when it ends elsewhere)."""
    on = at_goal(paths, goals)
    if on.shape[0] == 0:
        return np.zeros(on.shape[1], np.int64)
    # Last timestep off the goal, +1; 0 for agents that never leave it.
    off = ~on
    last_off = np.where(off.any(axis=0), on.shape[0] - 1 - np.argmax(off[::-1], axis=0), -1)
    return (last_off + 1).astype(np.int64)


def sum_of_costs(paths: np.ndarray, goals: np.ndarray) -> int:
    return int(costs(paths, goals).sum())


def sum_of_loss(paths: np.ndarray, goals: np.ndarray) -> int:
    """Timesteps t >= 1 at which an agent is not resting on its goal (at t-1 and t)."""
    on = at_goal(paths, goals)
    if on.shape[0] < 2:
        return 0
    return int((~(on[1:] & on[:-1])).sum())


def lower_bounds(instance: Any) -> tuple[int, int]:
    """(makespan LB, SOC LB): max and sum of the BFS distances start -> goal."""
    d = np.asarray(instance.distances())
    if (d < 0).any():
        i = int(np.argmax(d < 0))
        raise SolutionFormatError(f"agent {i} cannot reach its goal on this map")
    return int(d.max(initial=0)), int(d.sum())


def _pairs(text: str) -> np.ndarray:
    """`(x,y),(x,y),...` -> int32 [N, 2] of (row, col)."""
    xy = np.array(_PAIR.findall(text), dtype=np.int64).reshape(-1, 2)
    return xy[:, ::-1].astype(np.int32)


def _fmt_pairs(rc: np.ndarray) -> str:
    # One join over all agents; the map is at most a few thousand cells wide, so str()
    # of the ints is the whole cost.
    return "".join(f"({c},{r})," for r, c in rc.tolist())


def make_header(
    instance: Any,
    paths: np.ndarray,
    *,
    map_file: str,
    solver: str,
    solved: bool,
    comp_time_ms: float,
    seed: int,
) -> dict[str, Any]:
    """The LaCAM3 header of a plan of `instance`."""
    goals = np.asarray(instance.goals)
    el_lb, soc_lb = lower_bounds(instance)
    return {
        "agents": int(instance.agents),
        "map_file": Path(map_file).name,
        "solver": solver,
        "solved": int(bool(solved)),
        "soc": sum_of_costs(paths, goals),
        "soc_lb": soc_lb,
        "makespan": max(int(paths.shape[0]) - 1, 0),
        "makespan_lb": el_lb,
        "sum_of_loss": sum_of_loss(paths, goals),
        "sum_of_loss_lb": soc_lb,
        "comp_time": round(float(comp_time_ms), 3),
        "seed": int(seed),
    }


def write_solution(
    path: str | Path, paths: np.ndarray, header: dict[str, Any], instance: Any = None
) -> None:
    """Write `paths` (int [T+1, N, 2] of (row, col)) with `header` (see `make_header`);
    `starts=` and `goals=` lines come from `instance` when given."""
    paths = np.asarray(paths)
    lines = [f"{k}={header[k]}" for k in HEADER_KEYS if k in header]
    lines += [f"{k}={v}" for k, v in header.items() if k not in HEADER_KEYS]
    if instance is not None:
        lines.append("starts=" + _fmt_pairs(np.asarray(instance.starts)))
        lines.append("goals=" + _fmt_pairs(np.asarray(instance.goals)))
    lines.append("solution=")
    lines += [f"{t}:{_fmt_pairs(config)}" for t, config in enumerate(paths)]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(lines) + "\n")


def read_solution(path: str | Path) -> Solution:
    """Read a LaCAM3-format result file (ours or LaCAM3's).

    Raises:
        SolutionFormatError: no `solution=` line, a timestep out of order, or timesteps
            with different agent counts (the message names file:line).
        FileNotFoundError, OSError: the file cannot be read.
    """
    header: dict[str, Any] = {}
    configs: list[np.ndarray] = []
    in_solution = False
    with open(path) as f:
        for no, raw in enumerate(f, start=1):
            line = raw.strip()
            if not line:
                continue
            where = f"{path}:{no}"
            if not in_solution:
                if line.startswith("solution="):
                    in_solution = True
                    continue
                key, eq, value = line.partition("=")
                if eq:
                    header[key.strip()] = _value(value.strip())
                continue  # free text lines (LaCAM3's planner message) are kept out
            t_text, colon, rest = line.partition(":")
            if not colon or not t_text.strip().isdigit():
                raise SolutionFormatError(f"{where}: expected 't:(x,y),...', got {line[:60]!r}")
            t = int(t_text)
            if t != len(configs):
                raise SolutionFormatError(f"{where}: timestep {t}, expected {len(configs)}")
            config = _pairs(rest)
            if configs and len(config) != len(configs[0]):
                raise SolutionFormatError(
                    f"{where}: timestep {t} has {len(config)} agents, timestep 0 has "
                    f"{len(configs[0])}"
                )
            configs.append(config)
    if not in_solution:
        raise SolutionFormatError(f"{path}: no 'solution=' line: not a LaCAM3 result file")
    if "agents" in header and configs and header["agents"] != len(configs[0]):
        raise SolutionFormatError(
            f"{path}: header says agents={header['agents']} but timestep 0 has "
            f"{len(configs[0])} positions"
        )
    n = len(configs[0]) if configs else int(header.get("agents", 0) or 0)
    paths = np.stack(configs) if configs else np.zeros((0, n, 2), np.int32)
    return Solution(paths=paths, header=header)


def _value(text: str) -> Any:
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


__all__ = [
    "HEADER_KEYS",
    "Solution",
    "SolutionFormatError",
    "costs",
    "lower_bounds",
    "make_header",
    "read_solution",
    "sum_of_costs",
    "sum_of_loss",
    "write_solution",
]

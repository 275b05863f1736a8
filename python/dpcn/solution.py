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
from dpcn.atomic import atomic_open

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
# The grammar of one timestep's line, ASCII only (`re.ASCII`: `\d` would also take
# digits such as "\u0663", which int() reads but no solver writes): `t:` then pairs
# `(x,y)` separated by commas, with an optional trailing comma and spaces anywhere.
_NUM = r"\s*(-?[0-9]+)\s*"
_PAIR = re.compile(rf"\({_NUM},{_NUM}\)", re.ASCII)
_PAIR_NC = r"\(\s*-?[0-9]+\s*,\s*-?[0-9]+\s*\)"
_PAIRS = re.compile(rf"\s*(?:{_PAIR_NC}\s*,\s*)*(?:{_PAIR_NC}\s*,?\s*)?", re.ASCII)
_PAIR_SPACED = re.compile(rf"\s*{_PAIR_NC}\s*", re.ASCII)
_STEP = re.compile(r"([0-9]{1,12})\s*:(.*)", re.ASCII | re.DOTALL)
_INT = re.compile(r"-?[0-9]{1,30}", re.ASCII)
_FLOAT = re.compile(r"-?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]{1,4})?", re.ASCII)
#: Coordinates must fit int32 (the plan's dtype) even when no map bounds them.
COORD_LIMIT = 2**31 - 1


class SolutionFormatError(DpcnError, ValueError):
    """A malformed solution file; the message names file:line."""


class OffMapError(SolutionFormatError):
    """A well-formed solution file with a position off the map: an invalid plan rather
    than an unreadable file (the message names file:line, the agent and the timestep)."""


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
    return bounds_of(np.asarray(instance.distances()))


def bounds_of(d: np.ndarray) -> tuple[int, int]:
    """(makespan LB, SOC LB) from every agent's distance start -> goal (-1: unreachable,
    refused)."""
    if (d < 0).any():
        i = int(np.argmax(d < 0))
        raise SolutionFormatError(f"agent {i} cannot reach its goal on this map")
    return int(d.max(initial=0)), int(d.sum())


def _pairs(text: str, where: str, t: int, bounds: tuple[int, int]) -> np.ndarray:
    """`(x,y),(x,y),...` -> int32 [N, 2] of (row, col), each x < bounds[1] (the width)
    and y < bounds[0] (the height), both >= 0; anything else raises naming `where`
    (file:line), the agent and timestep `t`."""
    if _PAIRS.fullmatch(text) is None:
        raise SolutionFormatError(
            f"{where}: timestep {t}: expected '(x,y),(x,y),...', got {_junk(text)!r}"
        )
    found = _PAIR.findall(text)
    for i, (x, y) in enumerate(found):
        # Longer than any int32 (and than int()'s digit limit): out of range, unparsed.
        if len(x.lstrip("-")) > 10 or len(y.lstrip("-")) > 10:
            _off_map(where, t, i, x, y, bounds)
    xy = np.array(found, dtype=np.int64).reshape(-1, 2)
    bad = (xy < 0).any(axis=1) | (xy[:, 0] >= bounds[1]) | (xy[:, 1] >= bounds[0])
    if bad.any():
        i = int(np.argmax(bad))
        _off_map(where, t, i, found[i][0], found[i][1], bounds)
    return xy[:, ::-1].astype(np.int32)


def _off_map(where: str, t: int, agent: int, x: str, y: str, bounds: tuple[int, int]) -> None:
    shown = f"({x[:20]},{y[:20]})"
    if bounds == (COORD_LIMIT, COORD_LIMIT):
        raise SolutionFormatError(
            f"{where}: agent {agent} at timestep {t}: {shown} is out of range (x and y "
            f"must be in 0..{COORD_LIMIT - 1})"
        )
    raise OffMapError(
        f"{where}: agent {agent} is off the map at timestep {t}: (x,y) = {shown}, the map "
        f"is {bounds[1]} wide (x < {bounds[1]}) and {bounds[0]} high (y < {bounds[0]})"
    )


def _junk(text: str) -> str:
    """The part of a timestep's line from where its grammar breaks, for the message."""
    pos = 0
    while True:
        m = _PAIR_SPACED.match(text, pos)
        if m is None:
            return text[pos : pos + 40]
        pos = m.end()
        if pos < len(text) and text[pos] == ",":
            pos += 1
            continue
        return text[pos : pos + 40]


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
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    # Atomic: a full disk or a file-size limit leaves no truncated plan, and names `path`.
    # Line by line: the text of a 10,000-agent plan is hundreds of MB.
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write("\n".join(lines) + "\n")
        for t, config in enumerate(paths):
            fh.write(f"{t}:{_fmt_pairs(config)}\n")


def read_solution(path: str | Path, map_shape: tuple[int, int] | None = None) -> Solution:
    """Read a LaCAM3-format result file (ours or LaCAM3's).

    `map_shape` (height, width) bounds the coordinates: a position off the map raises
    `OffMapError` naming the line, the agent and the timestep. Without it they must fit
    int32.

    Raises:
        SolutionFormatError: text that is not UTF-8, no `solution=` line, a timestep out
            of order, a line that is not `t:(x,y),...` (junk between pairs included), a
            coordinate out of range, or timesteps with different agent counts (the
            message names file:line).
        FileNotFoundError, OSError: the file cannot be read.
    """
    bounds = (COORD_LIMIT, COORD_LIMIT) if map_shape is None else tuple(map(int, map_shape))
    header: dict[str, Any] = {}
    configs: list[np.ndarray] = []
    in_solution = False
    with open(path, "rb") as f:
        for no, raw_bytes in enumerate(f, start=1):
            where = f"{path}:{no}"
            try:
                raw = raw_bytes.decode("utf-8")
            except UnicodeDecodeError as e:
                raise SolutionFormatError(
                    f"{where}: not UTF-8 text (byte 0x{raw_bytes[e.start]:02x} at column "
                    f"{e.start + 1}): not a LaCAM3 result file"
                ) from None
            if no == 1:
                raw = raw.removeprefix("\ufeff")  # a byte-order mark from some editors
            line = raw.strip()
            if not line:
                continue
            if not in_solution:
                if line.startswith("solution="):
                    if line != "solution=":
                        raise SolutionFormatError(
                            f"{where}: expected 'solution=' alone, got {line[:60]!r}"
                        )
                    in_solution = True
                    continue
                key, eq, value = line.partition("=")
                if eq:
                    header[key.strip()] = _value(value.strip())
                continue  # free text lines (LaCAM3's planner message) are kept out
            step = _STEP.fullmatch(line)
            if step is None:
                raise SolutionFormatError(f"{where}: expected 't:(x,y),...', got {line[:60]!r}")
            t = int(step.group(1))
            if t != len(configs):
                raise SolutionFormatError(f"{where}: timestep {t}, expected {len(configs)}")
            config = _pairs(step.group(2), where, t, bounds)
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
    agents = header.get("agents", 0)
    n = len(configs[0]) if configs else (agents if isinstance(agents, int) else 0)
    if not configs and not 0 <= n <= COORD_LIMIT:
        raise SolutionFormatError(f"{path}: agents={n} is out of range")
    paths = np.stack(configs) if configs else np.zeros((0, n, 2), np.int32)
    return Solution(paths=paths, header=header)


def _value(text: str) -> Any:
    """A header value: an int or a float where it reads as one (ASCII digits only),
    else the string."""
    if _INT.fullmatch(text):
        return int(text)
    if _FLOAT.fullmatch(text):
        return float(text)
    return text


__all__ = [
    "HEADER_KEYS",
    "OffMapError",
    "Solution",
    "SolutionFormatError",
    "bounds_of",
    "costs",
    "lower_bounds",
    "make_header",
    "read_solution",
    "sum_of_costs",
    "sum_of_loss",
    "write_solution",
]

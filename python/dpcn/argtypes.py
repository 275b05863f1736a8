"""Argument types for the CLI's numeric flags: each refuses, at parse time and naming the
flag, a value the core could not take (a negative count, an integer past 64 bits, a NaN
or infinite duration), so that no bad number reaches the core or ends in a traceback.

argparse prints `dpcn CMD: error: argument --FLAG: MESSAGE` for them.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

#: Largest seed the core takes (a u64).
SEED_MAX = 2**64 - 1
#: Largest count the core takes for agents, envs, steps, threads (a u32).
COUNT_MAX = 2**32 - 1

#: The one default of every command's --threads (eval, solve, rollout, train, bench env)
#: and of the Python API's `threads`: 0, one worker thread of the core per CPU core.
#: Results do not depend on it (every draw of episode g is a function of (seed, g)), but
#: for the LaCAM* refiners of one time-budgeted instance (`--lacam-refiners 0`).
THREADS_DEFAULT = 0
THREADS_HELP = (
    "worker threads of the Rust core (default 0: one per CPU core). Results do not depend on "
    "it; one instance's LaCAM* refinement under a time budget runs one refiner per thread "
    "(its result varies with the machine's load anyway)"
)


def int_in(lo: int, hi: int = COUNT_MAX) -> Callable[[str], int]:
    """An integer in lo..hi (inclusive)."""

    def parse(text: str) -> int:
        try:
            v = int(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if not lo <= v <= hi:
            shown = text if len(text) <= 40 else text[:37] + "..."
            raise argparse.ArgumentTypeError(f"expected an integer in {lo}..{hi}, got {shown}")
        return v

    parse.__name__ = "integer"
    return parse


def finite_float(lo: float = 0.0, strict: bool = False) -> Callable[[str], float]:
    """A finite number >= lo (> lo with `strict`)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
        if not math.isfinite(v) or v < lo or (strict and v == lo):
            op = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"expected a finite number {op} {lo:g}, got {text}")
        return v

    parse.__name__ = "number"
    return parse


seed = int_in(0, SEED_MAX)
count = int_in(0)
positive = int_in(1)
#: Longest lifelong run of `dpcn solve --horizon`: the whole run's positions are kept for
#: the plan and the animation (T x N cells), and POGEMA's lifelong runs are 256 to 512
#: timesteps; 100,000 runs in minutes with a few agents.
HORIZON_MAX = 100_000
horizon = int_in(1, HORIZON_MAX)
seconds = finite_float(0.0)

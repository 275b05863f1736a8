"""Episode metrics with the names used everywhere (DESIGN §6), computed as the core's
``metrics::summarize`` does, so Python-driven and Rust-only runs report equal numbers.

SR = success_rate; EL = mean_el and TM = mean_tm are means over solved episodes (NaN
when none solved); per-step rates divide by all env-steps.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any


def summarize(records: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate episode dicts (``DPCNEnv.take_episodes`` rows) into one summary."""
    n = solved = el = tm = 0
    collisions = env_steps = agent_steps = rounds = sets = fallbacks = 0
    for r in records:
        n += 1
        steps = int(r["steps"])
        if r["solved"]:
            solved += 1
            el += steps
            tm += int(r["moves"])
        collisions += int(r["collisions"])
        env_steps += steps
        agent_steps += steps * int(r["agents"])
        rounds += int(r["rounds"])
        sets += int(r["conflict_sets"])
        fallbacks += int(r["fallbacks"])
    per_step = max(env_steps, 1)
    return {
        "episodes": n,
        "success_rate": solved / max(n, 1),
        "mean_el": el / solved if solved else math.nan,
        "mean_tm": tm / solved if solved else math.nan,
        "collisions": collisions,
        "mean_rounds": rounds / per_step,
        "conflict_sets_per_step": sets / per_step,
        "fallbacks_per_step": fallbacks / per_step,
        "agent_steps": agent_steps,
        "env_steps": env_steps,
    }

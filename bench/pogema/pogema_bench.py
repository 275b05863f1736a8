"""POGEMA baseline: env.step throughput (agent-steps/s) under uniformly random actions.

Run inside .venv-pogema (see setup.sh). Only env.step time is counted; resets are
timed separately so map generation does not pollute the step number. Observations
are built as POGEMA ships them (pogema 1.4.0 has no switch to skip them).
"""

import argparse
import json
import statistics
import time

import numpy as np
import pogema
from pogema import GridConfig, pogema_v0

# name, agents, height, width, density, steps per repeat (None: from the agent-step budget)
DEFAULT_CONFIGS = [
    ("8a_40x40_d30", 8, 40, 40, 0.30, None),
    ("256a_100x100_d15", 256, 100, 100, 0.15, None),
]
# POGEMA runs ~130-180k agent-steps/s on both defaults, so a fixed agent-step budget
# gives ~3 s per repeat (2000 steps for 256 agents; 2000 steps for 8 agents would be ~0.1 s).
AGENT_STEP_BUDGET = 512_000
NUM_ACTIONS = 5  # stay, up, down, left, right (GridConfig.MOVES)


def parse_config(spec):
    name, agents, hw, density = spec.split(":")
    h, w = (int(v) for v in hw.lower().split("x"))
    return (name, int(agents), h, w, float(density), None)


def make_env(agents, h, w, density, seed):
    gc = GridConfig(
        num_agents=agents,
        height=h,
        width=w,
        density=density,
        seed=seed,
        obs_radius=1,  # 3x3 view
        on_target="nothing",  # agents stay on goal (classic MAPF); no disappearing
        max_episode_steps=512 if max(h, w) >= 100 else 256,
        # collision_system left at default 'priority' (agents move in index order)
    )
    return pogema_v0(grid_config=gc), gc


def run_repeat(env, actions, seed):
    step_time = reset_time = 0.0
    resets = 0
    t = time.perf_counter()
    env.reset(seed=seed)
    reset_time += time.perf_counter() - t
    for a in actions:
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        step_time += time.perf_counter() - t
        if all(term) or all(trunc):
            t = time.perf_counter()
            env.reset()
            reset_time += time.perf_counter() - t
            resets += 1
    return step_time, reset_time, resets


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument(
        "--config",
        action="append",
        type=parse_config,
        help="NAME:AGENTS:HxW:DENSITY (repeatable; replaces the defaults)",
    )
    ap.add_argument("--steps", type=int, help="steps per repeat (default: per config)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--json", action="store_true", help="print one final JSON line")
    args = ap.parse_args()

    results = []
    for name, agents, h, w, density, steps in args.config or DEFAULT_CONFIGS:
        steps = args.steps or steps or max(100, AGENT_STEP_BUDGET // agents)
        env, gc = make_env(agents, h, w, density, args.seed)
        # Pre-generated python-int lists: no RNG or numpy->list conversion inside the timed loop.
        rng = np.random.default_rng(args.seed)
        actions = rng.integers(NUM_ACTIONS, size=(steps, agents)).tolist()
        run_repeat(env, actions[: min(steps, 20)], args.seed)  # warm-up
        reps = []
        for r in range(args.repeats):
            st, rt, nres = run_repeat(env, actions, args.seed)
            reps.append(agents * steps / st)
            print(
                f"{name} rep {r}: {reps[-1]:,.0f} agent-steps/s "
                f"({steps} steps in {st:.2f}s; {nres} mid-run resets took {rt:.3f}s)",
                flush=True,
            )
        med = statistics.median(reps)
        print(
            f"{name}: median {med:,.0f} agent-steps/s ({med / agents:,.1f} env-steps/s), "
            f"episode_len={gc.max_episode_steps}",
            flush=True,
        )
        results.append(
            {
                "name": name,
                "agents": agents,
                "size": f"{h}x{w}",
                "density": density,
                "steps_per_repeat": steps,
                "max_episode_steps": gc.max_episode_steps,
                "pogema_agent_steps_per_s": med,
                "repeats": reps,
            }
        )
    if args.json:
        print(json.dumps({"configs": results, "pogema_version": pogema.__version__}))


if __name__ == "__main__":
    main()

"""Replay plans inside POGEMA and print its metrics (CSR, ISR, SoC, makespan, ep_length).

Run inside .venv-pogema: `python bench/pogema/replay.py PLANS.json`. PLANS.json is a list
of `{"map": [rows of . and #], "starts": [[row, col], ...], "goals": [...], "horizon": T,
"paths": [[[row, col] per agent] per timestep t = 0..]}`; each plan is executed as
actions (stay, up, down, left, right: POGEMA's MOVES) in a MAPF-mode env (`on_target:
nothing`, soft collisions, the benchmark's settings) and POGEMA's own metric wrappers
report. Prints a JSON list with one metrics dict per plan.
"""

import json
import sys

from pogema import GridConfig, pogema_v0

MOVES = {(0, 0): 0, (-1, 0): 1, (1, 0): 2, (0, -1): 3, (0, 1): 4}


def replay(plan):
    gc = GridConfig(
        map="\n".join(plan["map"]),
        agents_xy=plan["starts"],
        targets_xy=plan["goals"],
        num_agents=len(plan["starts"]),
        max_episode_steps=plan["horizon"],
        on_target="nothing",
        collision_system="soft",
        observation_type="MAPF",
        seed=0,
    )
    env = pogema_v0(grid_config=gc)
    env.reset(seed=0)
    paths = plan["paths"]
    for t in range(1, len(paths)):
        acts = [
            MOVES[(b[0] - a[0], b[1] - a[1])] for a, b in zip(paths[t - 1], paths[t], strict=True)
        ]
        _, _, term, trunc, infos = env.step(acts)
        if all(term) or all(trunc):
            return dict(infos[0]["metrics"], steps_fed=t)
    return {"error": f"episode did not end after {len(paths) - 1} steps"}


def main():
    plans = json.load(open(sys.argv[1]))
    print(json.dumps([replay(p) for p in plans]))


if __name__ == "__main__":
    main()

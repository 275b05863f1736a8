"""Every MAPF and lifelong MAPF instance of the POGEMA benchmark's four families, built
by POGEMA itself.

Run inside .venv-pogema (bench/pogema/setup.sh installs pogema 1.4.0 and PyYAML there):

    .venv-pogema/bin/python bench/pogema/instances.py ../shared/pogema-benchmark --digest \
        > tests/data/pogema_digest.json
    .venv-pogema/bin/python bench/pogema/instances.py ../shared/pogema-benchmark --dump FILE
    .venv-pogema/bin/python bench/pogema/instances.py ../shared/pogema-benchmark --lifelong \
        --digest > tests/data/pogema_lifelong_digest.json

Each instance is made the way the benchmark's evaluation ran it (pogema-toolbox: the
`environment:` grid of the -mapf.yaml, no `scenarios:`): `GridConfig(map=<maps.yaml
entry>, num_agents=N, seed=S, ...)`, `pogema_v0`, `reset(seed=S)`, and the starts, goals
and obstacles of the unpadded map read back from the env's grid. `--digest` prints one
sha256 per family and agent count (the hash of the per-instance hashes, in grid order:
maps, then seeds), the same hash `dpcn.eval.pogema.family_digests` computes from the
project's loader; `--dump` writes every instance as JSON for a per-instance comparison.
`--lifelong` reads the `-lmapf.yaml` grids (`on_target: restart`) the same way and adds
each agent's goal sequence as POGEMA writes it (`get_lifelong_targets_xy`: goals until
their Manhattan legs from the start sum to the horizon), hashed after the goals.
"""

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import yaml
from pogema import GridConfig, pogema_v0

FAMILIES = {
    "random": "01-random",
    "mazes": "02-mazes",
    "warehouse": "03-warehouse",
    "movingai": "04-movingai",
}


def grid_values(v):
    return v["grid_search"] if isinstance(v, dict) else [v]


def pogema_instance(map_str, env_cfg, agents, seed, lifelong=False):
    gc = GridConfig(
        map=map_str,
        num_agents=agents,
        seed=seed,
        max_episode_steps=env_cfg["max_episode_steps"],
        on_target=env_cfg["on_target"],
        collision_system=env_cfg["collision_system"],
        observation_type=env_cfg.get("observation_type", "MAPF"),
    )
    env = pogema_v0(grid_config=gc)
    env.reset(seed=seed)
    grid = env.unwrapped.grid
    blocked = np.asarray(grid.get_obstacles(ignore_borders=True)).astype(bool)
    starts = np.asarray(grid.get_agents_xy(ignore_borders=True), np.int64).reshape(-1, 2)
    goals = np.asarray(grid.get_targets_xy(ignore_borders=True), np.int64).reshape(-1, 2)
    if not lifelong:
        return blocked, starts, goals, None
    seqs = env.unwrapped.get_lifelong_targets_xy(ignore_borders=True)
    seqs = [np.asarray(q, np.int64).reshape(-1, 2) for q in seqs]
    return blocked, starts, goals, seqs


def digest(blocked, starts, goals, seqs):
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(blocked, np.uint8).tobytes())
    h.update(np.asarray(blocked.shape, np.int64).tobytes())
    h.update(np.ascontiguousarray(starts, np.int64).tobytes())
    h.update(np.ascontiguousarray(goals, np.int64).tobytes())
    for q in seqs or []:
        h.update(np.asarray([len(q)], np.int64).tobytes())
        h.update(np.ascontiguousarray(q, np.int64).tobytes())
    return h.hexdigest()


def family_instances(root, family, lifelong=False):
    folder = Path(root) / FAMILIES[family]
    maps = yaml.safe_load((folder / "maps.yaml").read_text())
    kind = "lmapf" if lifelong else "mapf"
    spec = yaml.safe_load((folder / f"{FAMILIES[family]}-{kind}.yaml").read_text())
    env_cfg = spec["environment"]
    names = grid_values(env_cfg["map_name"])
    seeds = grid_values(env_cfg["seed"])
    for agents in grid_values(env_cfg["num_agents"]):
        for name in names:
            for seed in seeds:
                inst = pogema_instance(maps[name], env_cfg, agents, seed, lifelong)
                yield agents, name, seed, inst


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", help="the POGEMA benchmark directory (01-random, ... inside)")
    ap.add_argument("--digest", action="store_true", help="print the per-cell digests (JSON)")
    ap.add_argument("--dump", metavar="FILE", help="write every instance as JSON")
    ap.add_argument("--families", default=",".join(FAMILIES), help="comma list")
    ap.add_argument("--lifelong", action="store_true", help="the -lmapf.yaml instances")
    args = ap.parse_args()
    import pogema

    digests, dump = {}, {}
    for family in args.families.split(","):
        cells = {}
        for agents, name, seed, inst in family_instances(args.root, family, args.lifelong):
            blocked, starts, goals, seqs = inst
            key = f"{family}_{agents}a"
            cells.setdefault(key, hashlib.sha256()).update(digest(*inst).encode())
            if args.dump:
                rec = {
                    "map_name": name,
                    "seed": seed,
                    "blocked": ["".join("#" if b else "." for b in row) for row in blocked],
                    "starts": starts.tolist(),
                    "goals": goals.tolist(),
                }
                if seqs is not None:
                    rec["sequences"] = [q.tolist() for q in seqs]
                dump.setdefault(key, []).append(rec)
        digests.update({k: h.hexdigest() for k, h in cells.items()})
        print(f"[pogema] {family}: {len(cells)} cells", file=sys.stderr, flush=True)
    if args.dump:
        Path(args.dump).write_text(json.dumps(dump))
    if args.digest or not args.dump:
        out = {
            "generator": f"pogema {pogema.__version__}, bench/pogema/instances.py",
            "hash": "sha256 over the per-instance sha256 hex digests, in grid order "
            "(maps, then seeds); per instance: blocked uint8 [H, W], shape int64 [2], "
            "starts int64 [N, 2], goals int64 [N, 2] (row, col of the unpadded map)"
            + (
                "; then per agent its goal sequence's length int64 [1] and cells int64 [L, 2]"
                if args.lifelong
                else ""
            ),
            "cells": digests,
        }
        print(json.dumps(out, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()

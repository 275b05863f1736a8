"""Run a dpcn planner through pogema-toolbox's own evaluation on a POGEMA benchmark file.

Runs in the POGEMA virtualenv (bash bench/pogema/setup.sh: pogema 1.4.0, pogema-toolbox
0.1.1), with dpcn importable there (`pip install dpcn`, or PYTHONPATH=python in a
checkout with the extension built). The benchmark's YAML is read as the toolbox reads it;
its `algorithms:` are replaced by one dpcn algorithm, and its grid search can be cut to
one team size and the first K instances (maps x seeds, in the benchmark's order).

    .venv-pogema/bin/python bench/pogema/toolbox_eval.py \\
        ../shared/pogema-benchmark/02-mazes/02-mazes-mapf.yaml --agents 16 --instances 8 \\
        --algorithm dpcn-lacam --out /tmp/toolbox

writes the toolbox's per-instance JSON, `OUT/<algorithm>.json`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml
from pogema_toolbox.create_env import Environment, create_env_base
from pogema_toolbox.evaluator import evaluation
from pogema_toolbox.registry import ToolboxRegistry

from dpcn.pogema_toolbox import ALGORITHMS, register


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("spec", help="a benchmark file, e.g. 02-mazes/02-mazes-mapf.yaml")
    p.add_argument("--agents", type=int, help="one team size of the file's grid")
    p.add_argument("--instances", type=int, help="the first K instances (maps x seeds)")
    p.add_argument("--algorithm", default="dpcn", choices=sorted(ALGORITHMS))
    p.add_argument("--options", default="{}", help="JSON: other dpcn planner options")
    p.add_argument("--out", required=True, help="folder for the toolbox's JSON")
    args = p.parse_args()

    spec = Path(args.spec)
    config = yaml.safe_load(spec.read_text())
    with open(spec.parent / "maps.yaml") as fh:
        ToolboxRegistry.register_maps(yaml.safe_load(fh))
    ToolboxRegistry.register_env("Environment", create_env_base, Environment)
    ToolboxRegistry.setup_logger("WARNING")
    register()

    env = config["environment"]
    if args.agents is not None:
        env["num_agents"] = {"grid_search": [args.agents]}
    if args.instances is not None:
        maps = (
            env["map_name"]["grid_search"]
            if isinstance(env["map_name"], dict)
            else [env["map_name"]]
        )
        seeds = env["seed"]["grid_search"] if isinstance(env["seed"], dict) else [env["seed"]]
        keep = [(m, s) for m in maps for s in seeds][: args.instances]
        env["map_name"] = {"grid_search": sorted({m for m, _ in keep}, key=maps.index)}
        env["seed"] = {"grid_search": sorted({s for _, s in keep}, key=seeds.index)}
    config["algorithms"] = {
        args.algorithm: {"name": args.algorithm, "options": json.loads(args.options)}
    }
    config.pop("results_views", None)
    config.pop("scenarios", None)
    evaluation(config, eval_dir=args.out)
    print(f"wrote {Path(args.out) / (args.algorithm + '.json')}")


if __name__ == "__main__":
    main()

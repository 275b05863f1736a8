"""The planner's flags, one spelling, one list of values and one default (the core's)
for every command that runs a planner: `dpcn eval`, `dpcn solve`, `dpcn rollout`.

A flag per field of the core's `PlannerSpec`; `planner_options(args)` turns them back
into `RunOptions` keywords. Adding a planner option: the core's spec, its flag here,
and its docs.
"""

from __future__ import annotations

import argparse
from typing import Any

from dpcn import _core, argtypes
from dpcn.eval.planner import PLANNER_DEFAULTS, PLANNER_FIELDS, policies_help

D = PLANNER_DEFAULTS


def add_threads_argument(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """--threads, with the one default and help of every command."""
    p.add_argument(
        "--threads",
        type=argtypes.count,
        default=argtypes.THREADS_DEFAULT,
        metavar="N",
        help=argtypes.THREADS_HELP,
    )


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: X)" where it says something: not for required flags, flags
    without a default, or help that names its default already."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.required or action.default in (None, argparse.SUPPRESS, False):
            return text
        if "default" in text.lower():
            return text
        return super()._get_help_string(action)


def _choices(help_of: dict[str, str]) -> str:
    return "; ".join(f"{k}: {v}" for k, v in help_of.items())


def add_planner_arguments(p: argparse.ArgumentParser, *, full_planner: str | None = None) -> None:
    """--policy, --winner, --pnse, --shield, --shield-ties, --engine, --lacam-seconds,
    --lacam-nodes, --lacam-refine, --argmax. `full_planner` (solve's `dpcn`) adds that
    name and the `--planner` spelling."""
    g = p.add_argument_group("planner (defaults: the full DPCN, the shipped networks)")
    names = ["--policy"] if full_planner is None else ["--planner", "--policy"]
    values = policies_help() if full_planner is None else f"{full_planner} | {policies_help()}"
    g.add_argument(
        *names,
        dest="policy",
        default=None,
        metavar="NAME",
        help=f"{values}. learned: the shipped intention network (the default); greedy, "
        "expert (PIBT), lacam: the core's planners; checkpoint:PATH: one you trained",
    )
    g.add_argument(
        "--winner",
        default=None,
        choices=_core.WINNER_RULES,
        help=f"who wins a conflict set: {_choices(_core.WINNER_HELP)} "
        "(default: pnse for a learned policy, else max-id)",
    )
    g.add_argument(
        "--pnse",
        default=None,
        metavar="PATH",
        help="PNSE checkpoint for --winner pnse and --shield-ties pnse (default: the shipped one)",
    )
    g.add_argument(
        "--shield",
        default=D["shield"],
        choices=_core.SHIELDS,
        help=f"{_choices(_core.SHIELD_HELP)} (default: {D['shield']})",
    )
    g.add_argument(
        "--shield-ties",
        default=D["shield_ties"],
        choices=_core.SHIELD_TIES,
        help=f"{_choices(_core.SHIELD_TIES_HELP)} (default: {D['shield_ties']})",
    )
    g.add_argument(
        "--engine",
        default=D["engine"],
        choices=_core.ENGINES,
        help=f"who runs a learned policy: {_choices(_core.ENGINE_HELP)} (default: {D['engine']})",
    )
    add_lacam_arguments(g)
    g.add_argument(
        "--argmax",
        action="store_true",
        help="take argmax intentions instead of sampling p_i (the paper samples; in "
        "lifelong MAPF argmax is the stronger pure DPCN: docs/results.md)",
    )


def add_lacam_arguments(g: Any) -> None:
    """LaCAM's budget and options (--lacam-seconds, --lacam-nodes, --lacam-refine,
    --lacam-no-scatter, --lacam-pibt-runs, --lacam-refiners), for every command that runs
    LaCAM."""
    g.add_argument(
        "--lacam-seconds",
        type=argtypes.seconds,
        default=D["lacam_seconds"],
        metavar="S",
        help="--policy lacam and --shield lacam: LaCAM's time budget in seconds, 0 for none "
        f"(not with --lacam-nodes 0; default: {D['lacam_seconds']:g})",
    )
    g.add_argument(
        "--lacam-nodes",
        type=argtypes.count,
        default=D["lacam_nodes"],
        metavar="N",
        help="--policy lacam and --shield lacam: LaCAM's node budget, 0 for none (not with "
        f"--lacam-seconds 0); it binds with --lacam-refine too (default: {D['lacam_nodes']})",
    )
    g.add_argument(
        "--lacam-refine",
        action="store_true",
        help="refine the sum of costs for the whole time budget (anytime, as lacam3): "
        "--policy lacam: LaCAM* with iterative refinement beside it after the first "
        "solution, following the cheapest plan found; --shield lacam: iterative "
        "refinement of the plan it follows (compare with published lacam3: "
        "--lacam-refine --lacam-seconds 1)",
    )
    g.add_argument(
        "--lacam-no-scatter",
        dest="lacam_scatter",
        action="store_false",
        help="--policy lacam and --shield lacam: PIBT without the space-utilization paths "
        "(scatter) that spread the agents (the classic LaCAM, for comparisons)",
    )
    g.add_argument(
        "--lacam-pibt-runs",
        type=argtypes.positive,
        default=D["lacam_pibt_runs"],
        metavar="K",
        help="--policy lacam and --shield lacam: PIBT runs per search node, the cheapest "
        f"configuration kept (at most 1000; default: {D['lacam_pibt_runs']})",
    )
    g.add_argument(
        "--lacam-no-iterative-refinement",
        dest="lacam_iterative_refinement",
        action="store_false",
        help="--policy lacam --lacam-refine: LaCAM* alone, without the iterative "
        "refinement (groups of agents re-planned around the others) that runs beside it "
        "(for comparisons)",
    )
    g.add_argument(
        "--lacam-refiners",
        type=argtypes.count,
        default=D["lacam_refiners"],
        metavar="K",
        help="--policy lacam --lacam-refine: K independent refiners side by side, each "
        "with its own stream and budget, the best plan kept (refiner 0 is the one-refiner "
        "search, so K never does worse under a node budget); 0: one per --threads thread "
        "when one instance runs (dpcn solve) under a time budget, else 1 (at most 256; "
        f"default: {D['lacam_refiners']}). A node-budgeted result is a function of the seed "
        "and K, never of the threads",
    )


def add_mode_argument(p: Any) -> None:
    """--mode, the core's list in the core's order, one line per choice."""
    p.add_argument(
        "--mode",
        default="test",
        choices=_core.MODES,
        help=_choices(_core.MODE_HELP) + " (default: test, the paper's evaluation)",
    )


def planner_options(args: argparse.Namespace) -> dict[str, Any]:
    """The `RunOptions` keywords of the planner flags (policy and winner as given:
    `default_planner` fills what is None)."""
    opts = {k: getattr(args, k) for k in PLANNER_FIELDS if hasattr(args, k)}
    opts["sample"] = not args.argmax
    return opts

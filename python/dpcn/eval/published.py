"""Published per-instance results on the POGEMA benchmark, side by side with dpcn's.

`DIR/published/NN-family/METHOD.json` (the POGEMA benchmark's `raw_data_MAPF/` and the
MAPF-GPT-DDG authors' metrics): a list of records `{"metrics": {"CSR", "ISR", "SoC",
"makespan", "ep_length", "runtime", ...}, "env_grid_search": {"num_agents", "map_name"
and/or "seed"}, "algorithm"}`, one per instance. A record is matched to a dpcn instance
by (map_name, seed, agents), the keys it lacks taking the family's single value; a file
whose records do not tell the instances of a cell apart (EPH on the warehouse names no
seed) is summarized over the whole cell and not compared per instance.

`LaCAM` is lacam3 run inside POGEMA. The `makespan` field is what dpcn's makespan is
compared with: on every solved published instance of every method it is at least the
largest start-goal distance of the instance as dpcn reads it (and equal to it on many),
while LaCAM's `ep_length` is one below its `makespan`, below that bound on hundreds of
instances.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from dpcn.eval import EvalError

#: File stems under published/<family>/, in the order tables show them; labels for them.
METHODS = ("LaCAM", "MAPF-GPT-DDG-2M", "MAPF-GPT-85M", "MAPF-GPT-2M", "SCRIMP", "DCC", "EPH")
LABELS = {
    "LaCAM": "lacam3",
    "MAPF-GPT-DDG-2M": "DDG-2M",
    "MAPF-GPT-85M": "GPT-85M",
    "MAPF-GPT-2M": "GPT-2M",
    "SCRIMP": "SCRIMP",
    "DCC": "DCC",
    "EPH": "EPH",
}
Key = tuple[str, int, int]  # (map_name, seed, agents)


@lru_cache(maxsize=16)
def load_method(
    root: str, folder: str, method: str, map_name: str, seed: int, results: str = "published"
) -> tuple[dict[Key, dict[str, Any]], dict[int, list[dict[str, Any]]]] | None:
    """(records by instance key, records by agent count) of one published file; None
    when the file is absent. `map_name`/`seed`: the family's value for a missing key;
    `results`: `published` (MAPF) or `published-lifelong`."""
    path = Path(root) / results / folder / f"{method}.json"
    if not path.is_file():
        return None
    try:
        records = json.loads(path.read_text())
        by_key: dict[Key, dict[str, Any]] = {}
        by_agents: dict[int, list[dict[str, Any]]] = {}
        ambiguous = False
        for r in records:
            g, m = r["env_grid_search"], r["metrics"]
            key = (str(g.get("map_name", map_name)), int(g.get("seed", seed)), int(g["num_agents"]))
            by_agents.setdefault(key[2], []).append(m)
            ambiguous |= key in by_key
            by_key[key] = m
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise EvalError(f"{path}: not a published POGEMA result file: {e}") from e
    from dpcn.maps import check_pinned

    try:
        check_pinned("pogema", Path(root), path)
    except ValueError as e:
        raise EvalError(str(e)) from None
    return ({} if ambiguous else by_key), by_agents


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def matched_records(got: Any, per_instance: list[dict[str, Any]], agents: int) -> tuple:
    """A method's records on dpcn's instances: (dpcn record, theirs) pairs matched by
    (map_name, seed, agents), and their records (all of the agent count when none match,
    as in files without per-instance keys)."""
    by_key, by_agents = got
    pairs = []
    for r in per_instance:
        m = by_key.get((r["map_name"], int(r["seed"]), agents))
        if m is not None:
            pairs.append((r, m))
    theirs = [m for _, m in pairs] if pairs else by_agents.get(agents, [])
    return pairs, theirs


def published_block(
    setting: Any, per_instance: list[dict[str, Any]], root: Path, loaded: Any
) -> dict[str, dict[str, Any]]:
    """Per published method: `sr` (CSR), `isr`, `soc`, `makespan` and `runtime_s` (means
    over the same instances), `instances` (how many matched), `per_instance_match`, and
    on the instances both solve: `both_solved`, `soc_ratio` (mean of dpcn SoC / theirs)
    and `makespan_equal` (share with the same makespan). `loaded`: the setting's
    family as `pogema.load_family` read it."""
    fam = loaded.family
    default_map = loaded.spec["map_names"][0]
    default_seed = int(loaded.spec["seeds"][0])
    out: dict[str, dict[str, Any]] = {}
    for method in METHODS:
        got = load_method(str(root), fam.folder, method, default_map, default_seed)
        if got is None:
            continue
        pairs, theirs = matched_records(got, per_instance, setting.agents)
        matched = bool(pairs)
        if not theirs:
            continue
        both = [(r, m) for r, m in pairs if r["solved"] and m["CSR"] >= 1.0]
        ratios = [r["soc"] / m["SoC"] for r, m in both if r.get("soc") and m["SoC"]]
        out[method] = {
            "label": LABELS[method],
            "instances": len(theirs),
            "per_instance_match": matched,
            "sr": _mean([float(m["CSR"]) for m in theirs]),
            "isr": _mean([float(m["ISR"]) for m in theirs]),
            "soc": _mean([float(m["SoC"]) for m in theirs]),
            "makespan": _mean([float(m["makespan"]) for m in theirs]),
            "runtime_s": _mean([float(m["runtime"]) for m in theirs if "runtime" in m]),
            "both_solved": len(both) if matched else None,
            "soc_ratio": _mean(ratios) if matched else None,
            "makespan_equal": (
                _mean([float(r["makespan"] == m["makespan"]) for r, m in both]) if matched else None
            ),
        }
    return out


#: Lifelong MAPF: the files under published-lifelong/<family>/ (metric `avg_throughput`).
LIFELONG_METHODS = ("Follower", "RHCR", "MATS-LP", "ASwitcher", "LSwitcher")


def lifelong_block(
    setting: Any, per_instance: list[dict[str, Any]], root: Path, loaded: Any
) -> dict[str, dict[str, Any]]:
    """Per published lifelong method: `throughput` (mean `avg_throughput`) and
    `runtime_s` over the instances it shares with dpcn's run, `instances` (how many),
    `per_instance_match`, and `dpcn_throughput`: dpcn's mean over those same instances
    (MATS-LP was published on 50 of the warehouse's 128 seeds, 64 of movingai's maps).
    `loaded`: the setting's family as `pogema.setting_family` read it."""
    fam = loaded.family
    default_map = loaded.spec["map_names"][0]
    default_seed = int(loaded.spec["seeds"][0])
    out: dict[str, dict[str, Any]] = {}
    for method in LIFELONG_METHODS:
        got = load_method(
            str(root), fam.folder, method, default_map, default_seed, fam.published_dir
        )
        if got is None:
            continue
        pairs, theirs = matched_records(got, per_instance, setting.agents)
        matched = bool(pairs)
        if not theirs:
            continue
        try:
            tp = [float(m["avg_throughput"]) for m in theirs]
        except KeyError:
            raise EvalError(
                f"{root / fam.published_dir / fam.folder / method}.json: a record without "
                "metrics.avg_throughput"
            ) from None
        out[method] = {
            "label": method,
            "instances": len(theirs),
            "per_instance_match": matched,
            "throughput": _mean(tp),
            "dpcn_throughput": (
                _mean([r["goals_reached"] / max(r["steps"], 1) for r, _ in pairs])
                if matched
                else None
            ),
            "runtime_s": _mean([float(m["runtime"]) for m in theirs if "runtime" in m]),
        }
    return out


def lifelong_table(result: dict[str, Any]) -> Any:
    """The lifelong POGEMA settings of a result beside the published methods'
    throughput (goals per timestep) on the same instances; None when it holds none."""
    from rich import box
    from rich.table import Table

    rows = [s for s in result["settings"] if s.get("kind") == "pogema-lifelong"]
    if not rows:
        return None
    t = Table(
        title="POGEMA lifelong: dpcn beside the published results (throughput)",
        caption="TP: goals reached per timestep (POGEMA's avg_throughput), mean over the "
        "instances; the published TP on the same instances (MATS-LP: those it was run "
        "on, 50 warehouse seeds, 64 movingai maps); ASw, LSw: ASwitcher, LSwitcher",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        collapse_padding=True,
        show_edge=False,
    )
    cols = ["setting", "TP", "ET s", "Follower", "RHCR", "MATS-LP", "ASw", "LSw"]
    for c in cols:
        t.add_column(c, justify="left" if c == "setting" else "right", no_wrap=True)

    def f(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    for s in rows:
        pub = s.get("published") or {}
        t.add_row(
            s["setting"],
            f(s.get("throughput"), ".3f"),
            f(s.get("et"), ".2f"),
            *(f(pub.get(m, {}).get("throughput"), ".3f") for m in LIFELONG_METHODS),
        )
    return t


#: The published columns of the compact table (80 columns): CSR of each.
TABLE_METHODS = ("LaCAM", "MAPF-GPT-DDG-2M", "MAPF-GPT-85M", "SCRIMP")


def pogema_table(result: dict[str, Any]) -> Any:
    """The POGEMA settings of a result beside the published methods: SR (CSR), ISR, mean
    SoC over all instances, ET, SoC against lacam3's on the instances both solve, and
    the CSR of lacam3, MAPF-GPT-DDG-2M, MAPF-GPT-85M and SCRIMP on the same instances.
    None when the result holds no POGEMA setting."""
    from rich import box
    from rich.table import Table

    rows = [s for s in result["settings"] if s.get("kind") == "pogema"]
    if not rows:
        return None
    t = Table(
        title="POGEMA: dpcn beside the published results (CSR)",
        caption="SoC: mean over all instances (POGEMA's count); SoC/l3: mean dpcn/lacam3 "
        "on the instances both solve; CSR of lacam3, MAPF-GPT-DDG-2M, MAPF-GPT-85M and "
        "SCRIMP on the same instances",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        collapse_padding=True,
        show_edge=False,
    )
    cols = ["setting", "SR", "ISR", "SoC", "ET s", "SoC/l3", "lacam3", "DDG-2M", "85M", "SCRIMP"]
    for c in cols:
        t.add_column(c, justify="left" if c == "setting" else "right", no_wrap=True)

    def f(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    for s in rows:
        pub = s.get("published") or {}
        lacam = pub.get("LaCAM", {})
        t.add_row(
            s["setting"],
            f(s["sr"], ".3f"),
            f(s.get("isr"), ".3f"),
            f(s.get("pogema_soc"), ".0f"),
            f(s.get("et"), ".2f"),
            f(lacam.get("soc_ratio"), ".2f"),
            *(f(pub.get(m, {}).get("sr"), ".3f") for m in TABLE_METHODS),
        )
    return t


def planner_name(config: dict[str, Any]) -> str:
    """`pure DPCN`, `--shield pibt`, `--shield lacam`, `--policy lacam`, ... of a result."""
    policy, shield = config.get("policy", "?"), config.get("shield", "none")
    refined = " --lacam-refine" if config.get("lacam_refine") else ""
    if shield and shield != "none":
        return f"--shield {shield}" + (refined if shield == "lacam" else "")
    if policy in ("learned",) or policy.startswith("checkpoint:"):
        return "pure DPCN" + ("" if config.get("sample", True) else " --argmax")
    return f"--policy {policy}" + (refined if policy == "lacam" else "")


def markdown_tables(results: list[dict[str, Any]]) -> str:
    """One Markdown table per POGEMA family: the CSR of each result file (one planner
    each) and of each published method per agent count, then the mean seconds per
    instance (dpcn's ET, the published runtime), then SoC and makespan against lacam3's
    on the instances both solve (docs/pogema.md)."""
    cells: dict[str, dict[int, dict[str, Any]]] = {}
    planners: list[str] = []
    for res in results:
        name = planner_name(res["config"])
        if name not in planners:
            planners.append(name)
        for s in res["settings"]:
            if s.get("kind") != "pogema":
                continue
            cell = cells.setdefault(s["map"], {}).setdefault(s["agents"], {})
            cell[name] = s
    out = []
    for fam, by_agents in cells.items():
        pubs = [
            m
            for m in METHODS
            if any(m in (next(iter(c.values())).get("published") or {}) for c in by_agents.values())
        ]
        head = ["agents", *planners, *(LABELS[m] for m in pubs)]
        out += [f"**{fam}** (CSR; 128 instances per cell)", ""]
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        rt = [
            "| " + " | ".join(["s per instance", *planners, *(LABELS[m] for m in pubs)]) + " |",
            "|" + "---|" * len(head),
        ]
        for a in sorted(by_agents):
            c = by_agents[a]
            pub = next(iter(c.values())).get("published") or {}
            row, trow = [str(a)], [str(a)]
            for p in planners:
                s = c.get(p)
                row.append("-" if s is None else f"{s['sr']:.3f}")
                trow.append("-" if s is None or s.get("et") is None else f"{s['et']:.3f}")
            for m in pubs:
                pm = pub.get(m)
                row.append("-" if pm is None or pm["sr"] is None else f"{pm['sr']:.3f}")
                trow.append(
                    "-" if pm is None or pm["runtime_s"] is None else f"{pm['runtime_s']:.2f}"
                )
            out.append("| " + " | ".join(row) + " |")
            rt.append("| " + " | ".join(trow) + " |")
        out += ["", *rt, ""]
        ratio = [
            "| SoC / lacam3's (both solved) | "
            + " | ".join(planners)
            + " | --policy lacam: same makespan as lacam3 |"
        ]
        ratio.append("|" + "---|" * (len(planners) + 2))
        for a in sorted(by_agents):
            cells_r, same = [], []
            for p in planners:
                lac = ((by_agents[a].get(p) or {}).get("published") or {}).get("LaCAM")
                if not lac or lac.get("soc_ratio") is None:
                    cells_r.append("-")
                    continue
                cells_r.append(f"{lac['soc_ratio']:.2f} ({lac['both_solved']})")
                if p == "--policy lacam":
                    same.append(f"{lac['makespan_equal']:.2f}")
            ratio.append(f"| {a} | " + " | ".join(cells_r) + f" | {''.join(same) or '-'} |")
        out += [*ratio, ""]
    return "\n".join(out)


def lifelong_markdown(results: list[dict[str, Any]]) -> str:
    """One Markdown table per lifelong POGEMA family: the throughput of each result file
    (one planner each) and of each published method per agent count, on the same
    instances (docs/results.md)."""
    cells: dict[str, dict[int, dict[str, Any]]] = {}
    planners: list[str] = []
    for res in results:
        name = planner_name(res["config"])
        for s in res["settings"]:
            if s.get("kind") != "pogema-lifelong":
                continue
            if name not in planners:
                planners.append(name)
            cells.setdefault(s["map"], {}).setdefault(s["agents"], {})[name] = s
    out = []
    for fam, by_agents in cells.items():
        head = ["agents", *planners, *LIFELONG_METHODS]
        out += [f"**{fam}** (throughput, goals per timestep; 128 instances per cell)", ""]
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for a in sorted(by_agents):
            c = by_agents[a]
            pub = next(iter(c.values())).get("published") or {}
            row = [str(a)]
            for p in planners:
                s = c.get(p)
                row.append(
                    "-" if s is None or s.get("throughput") is None else f"{s['throughput']:.2f}"
                )
            for m in LIFELONG_METHODS:
                pm = pub.get(m)
                if pm is None or pm.get("throughput") is None:
                    row.append("-")
                elif pm["instances"] < len(next(iter(c.values()))["per_instance"]):
                    row.append(f"{pm['throughput']:.2f} ({pm['instances']})")
                else:
                    row.append(f"{pm['throughput']:.2f}")
            out.append("| " + " | ".join(row) + " |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":  # python -m dpcn.eval.published results/pogema/*.json
    import argparse
    import sys

    from dpcn.eval import EvalError
    from dpcn.eval.results import load_json

    ap = argparse.ArgumentParser(
        prog="python -m dpcn.eval.published",
        description="Markdown tables of POGEMA eval results beside the published ones "
        "(CSR, seconds per instance, SoC against lacam3's; lifelong: throughput), one "
        "family per block.",
    )
    ap.add_argument("results", nargs="+", help="result JSON files of `dpcn eval --suite pogema-*`")
    args = ap.parse_args()
    results = []
    for path in args.results:
        try:
            results.append(load_json(path))
        except OSError as e:
            sys.exit(f"python -m dpcn.eval.published: error: {path}: {e.strerror}")
        except EvalError as e:
            sys.exit(f"python -m dpcn.eval.published: error: {e}")
    print(markdown_tables(results))
    print(lifelong_markdown(results))

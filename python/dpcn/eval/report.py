"""Rich tables of a result, with the paper's DPCN EL/TM (the paper's Tables D2/D3) beside ours."""

from __future__ import annotations

from typing import Any

from rich.table import Table

from dpcn.eval.paper import PAPER_BENCHMARK_MAX_AGENTS


def _f(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def _pm(m: float | None, s: float | None) -> str:
    return "-" if m is None else f"{m:.2f} ±{s:.2f}"


def _diff(ours: float | None, paper: float | None) -> str:
    if ours is None or paper is None:
        return ""
    d = ours - paper
    color = "green" if d <= 0 else "red"
    return f"[{color}]{d:+.2f} ({d / paper:+.0%})[/{color}]"


def planner_title(cfg: dict[str, Any]) -> str:
    """The planner a result was made with, for titles: the spec's name where the file
    has it (shield and ties included), then the engine used and the step limit."""
    name = (cfg.get("planner") or {}).get("name") or f"{cfg['policy']}+{cfg['winner']}"
    engine = cfg.get("engine_used") or cfg.get("engine")
    return f"{name}, engine {engine}" if engine else name


#: The compact table's columns: they fit an 80-column terminal (`--wide`: every column).
COMPACT = ("setting", "SR", "EL", "EL/LB", "TM", "ET s")


def results_table(result: dict[str, Any], wide: bool = False) -> Table:
    """The result's table: compact by default (SR, EL, EL/LB, TM, ET and the paper's EL
    and TM beside them, 80 columns), every column with `wide`."""
    cfg = result["config"]
    title = (
        f"dpcn eval {cfg['suite']}: {planner_title(cfg)}, mode {cfg['mode']}, seed {cfg['seed']}"
    )
    has_paper = any(s.get("paper_el") is not None for s in result["settings"])
    if not wide:
        return _compact(result, title, has_paper)
    t = Table(
        title=title,
        caption="EL/TM over solved instances (mean ±std); "
        "paper: DPCN, Tables D2/D3; diff: ours - paper"
        if has_paper
        else None,
    )
    for col in (
        "setting",
        "dens",
        "n",
        "SR",
        "off/unsolved",
        "ET s",
        "EL",
        "EL LB",
        "EL/LB",
        "TM",
        "SOC",
        "SOC LB",
        "coll",
        "sets/st",
        "rounds/st",
        "fallb/st",
    ):
        t.add_column(col, justify="left" if col == "setting" else "right", no_wrap=True)
    if has_paper:
        for col in ("paper EL", "EL diff", "paper TM", "TM diff"):
            t.add_column(col, justify="right")
    for s in result["settings"]:
        coll = str(s["collisions"]) if s["collisions"] == 0 else f"[red]{s['collisions']}[/red]"
        row = [
            s["setting"],
            _f(s.get("density")),
            str(s["instances"]),
            # lifelong episodes have no end state: their throughput table follows
            "-" if s.get("kind") == "pogema-lifelong" else _sr(s["sr"]),
            _f(s.get("off_goal_unsolved"), ".1f"),
            _f(s.get("et"), ".4f"),
            _pm(s.get("el"), s.get("el_std")),
            _f(s.get("el_lb"), ".1f"),
            _f(s.get("el_over_lb"), ".3f"),
            _pm(s.get("tm"), s.get("tm_std")),
            _f(s.get("soc"), ".1f"),
            _f(s.get("soc_lb"), ".1f"),
            coll,
            _f(s.get("conflict_sets_per_step")),
            _f(s.get("rounds_per_step")),
            _f(s.get("fallbacks_per_step"), ".3f"),
        ]
        if has_paper:
            row += [
                _f(s.get("paper_el")),
                _diff(s.get("el"), s.get("paper_el")),
                _f(s.get("paper_tm")),
                _diff(s.get("tm"), s.get("paper_tm")),
            ]
        t.add_row(*row)
    return t


def _sr(sr: float) -> str:
    return f"{sr:.0%}" if sr in (0, 1) else f"{sr:.1%}"


def _compact(result: dict[str, Any], title: str, has_paper: bool) -> Table:
    from rich import box

    t = Table(
        title=title,
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        caption="EL, TM: means over solved instances; paper: DPCN, Tables D2/D3 "
        "(--wide: every column)"
        if has_paper
        else "EL, TM: means over solved instances (--wide: every column)",
    )
    cols = COMPACT + (("paper\nEL", "paper\nTM") if has_paper else ())
    for col in cols:
        t.add_column(col, justify="left" if col == "setting" else "right", no_wrap=True)
    for s in result["settings"]:
        row = [
            s["setting"],
            "-" if s.get("kind") == "pogema-lifelong" else _sr(s["sr"]),
            _f(s.get("el"), ".1f"),
            _f(s.get("el_over_lb"), ".3f"),
            _f(s.get("tm"), ".0f"),
            _f(s.get("et"), ".3f"),
        ]
        if has_paper:
            row += [_f(s.get("paper_el"), ".1f"), _f(s.get("paper_tm"), ".0f")]
        t.add_row(*row)
    return t


def benchmark_table(result: dict[str, Any]) -> Table | None:
    """Largest team solved per benchmark map (any instance; all instances) vs Fig. D3."""
    bench = [s for s in result["settings"] if s["kind"] == "benchmark"]
    if not bench:
        return None
    t = Table(title="benchmark maps: largest team solved (Fig. D3)")
    for col in ("map", "agents tried", "largest with SR>0", "largest with SR=100%", "paper DPCN"):
        t.add_column(col, justify="left" if col == "map" else "right")
    maps: dict[str, list[dict[str, Any]]] = {}
    for s in bench:
        maps.setdefault(s["map"], []).append(s)
    for m, rows in maps.items():
        any_ok = [r["agents"] for r in rows if r["sr"] > 0]
        all_ok = [r["agents"] for r in rows if r["sr"] >= 1]
        t.add_row(
            m,
            ",".join(str(r["agents"]) for r in rows),
            str(max(any_ok)) if any_ok else "-",
            str(max(all_ok)) if all_ok else "-",
            str(PAPER_BENCHMARK_MAX_AGENTS.get(m, "-")),
        )
    return t


def markdown_table(result: dict[str, Any]) -> str:
    """The result as a Markdown table (docs/results.md), paper columns where known."""
    cfg = result["config"]
    head = [
        "setting",
        "density",
        "n",
        "SR",
        "ET (s)",
        "EL",
        "TM",
        "collisions",
        "sets/step",
        "rounds/step",
        "fallbacks/step",
        "paper EL",
        "paper TM",
    ]
    lines = [
        f"**{cfg['suite']}**, policy `{cfg['policy']}`, winner `{cfg['winner']}`, mode "
        f"`{cfg['mode']}`, seed {cfg['seed']}, {cfg.get('total_wall_s', 0):.0f} s "
        f"(`{cfg.get('command', '')}`)",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for s in result["settings"]:
        row = [
            s["setting"],
            _f(s.get("density")),
            str(s["instances"]),
            f"{s['sr']:.3f}",
            _f(s.get("et"), ".4f"),
            _pm(s.get("el"), s.get("el_std")),
            _pm(s.get("tm"), s.get("tm_std")),
            str(s["collisions"]),
            _f(s.get("conflict_sets_per_step")),
            _f(s.get("rounds_per_step")),
            _f(s.get("fallbacks_per_step"), ".3f"),
            _f(s.get("paper_el")),
            _f(s.get("paper_tm")),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # python -m dpcn.eval.report RESULTS.json ... > tables.md
    import sys

    from dpcn.eval.results import load_json

    print("\n".join(markdown_table(load_json(p)) for p in sys.argv[1:]))

"""The paper's figures from eval results (matplotlib, the optional `plot` extra).

- Fig. D1 / D2 style (`sr_by_density.png`, `et_by_density.png`): one panel per team and
  map size, SR (ET) bars per obstacle density, one bar per result file.
- Fig. D3 style (`benchmark_sr.png`): SR against the agent count, one panel per benchmark
  map, one line per result file.
- POGEMA (`pogema_sr.png`): SR (CSR) against the agent count, one panel per POGEMA
  family, one line per result file and a dashed one per published method.
- Fig. D4 style (`ablation.png`): SR and EL against the agent count for the ablation
  suite, one line per result file (e.g. max-id, hr, random, later pnse).

Several result files (one per planner variant) are drawn side by side.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dpcn.eval import EvalError

MISSING = "dpcn plot needs matplotlib: pip install 'dpcn[plot]' (or pip install matplotlib)"


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise EvalError(MISSING) from e
    return plt


def series_label(result: dict[str, Any], path: str | Path | None = None) -> str:
    c = result["config"]
    label = f"{c['policy']} / {c['winner']}"
    if c.get("mode") and c["mode"] != "test":
        label += f" ({c['mode']})"
    return label


def _labels(results: list[dict[str, Any]], paths: list[Path]) -> list[str]:
    labels = [series_label(r) for r in results]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} [{p.stem}]" for lab, p in zip(labels, paths, strict=True)]
    return labels


def _density_groups(results: list[dict[str, Any]]) -> dict[str, dict[int, list[Any]]]:
    """'32 agents 30x30' -> {density%: [setting record per result or None]}"""
    groups: dict[str, dict[int, list[Any]]] = {}
    for k, res in enumerate(results):
        for s in res["settings"]:
            if s["kind"] != "random" or s.get("density_requested") is None:
                continue
            g = f"{s['agents']} agents {s['height']}x{s['width']}"
            d = round(s["density_requested"] * 100)
            slot = groups.setdefault(g, {}).setdefault(d, [None] * len(results))
            slot[k] = s
    return groups


def _bars(
    plt: Any,
    groups: dict[str, dict[int, list[Any]]],
    labels: list[str],
    key: str,
    ylabel: str,
    path: Path,
) -> None:
    n = len(groups)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n + 0.6, 3.4), squeeze=False)
    width = 0.8 / max(len(labels), 1)
    for ax, (g, by_d) in zip(axes[0], groups.items(), strict=True):
        dens = sorted(by_d)
        for k, lab in enumerate(labels):
            xs, ys = [], []
            for i, d in enumerate(dens):
                rec = by_d[d][k]
                if rec is not None and rec.get(key) is not None:
                    xs.append(i + (k - (len(labels) - 1) / 2) * width)
                    ys.append(rec[key])
            if xs:
                ax.bar(xs, ys, width=width, label=lab, color=f"C{k}")
        ax.set_xticks(range(len(dens)), [f"{d}%" for d in dens])
        ax.set_title(g)
        ax.set_xlabel("obstacle density")
        if key == "sr":
            ax.set_ylim(0, 1.05)
    axes[0][0].set_ylabel(ylabel)
    _save(fig, axes, path)
    plt.close(fig)


def _lines(
    plt: Any, panels: list[tuple[str, str, str, list[list[Any]]]], labels: list[str], path: Path
) -> None:
    """panels: (title, key, ylabel, per-result lists of setting records)."""
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n + 0.6, 3.4), squeeze=False)
    for ax, (title, key, ylabel, per_result) in zip(axes[0], panels, strict=True):
        for k, (lab, recs) in enumerate(zip(labels, per_result, strict=True)):
            pts = sorted((r["agents"], r[key]) for r in recs if r.get(key) is not None)
            if pts:
                ax.plot(
                    [p[0] for p in pts], [p[1] for p in pts], marker="o", label=lab, color=f"C{k}"
                )
        ax.set_title(title)
        ax.set_xlabel("agents")
        ax.set_ylabel(ylabel)
        if key == "sr":
            ax.set_ylim(-0.02, 1.05)
    _save(fig, axes, path)
    plt.close(fig)


def _pogema(
    plt: Any, results: list[dict[str, Any]], labels: list[str], fams: list[str], path: Path
) -> None:
    """SR against agents per POGEMA family: one solid line per result file, and dashed
    the published methods' CSR on the same instances (from the first result that holds
    each cell)."""
    from dpcn.eval.published import LABELS, METHODS

    fig, axes = plt.subplots(1, len(fams), figsize=(4.2 * len(fams) + 0.6, 3.6), squeeze=False)
    for ax, fam in zip(axes[0], fams, strict=True):
        cells: dict[int, dict[str, Any]] = {}
        for k, (lab, res) in enumerate(zip(labels, results, strict=True)):
            recs = [s for s in res["settings"] if s["kind"] == "pogema" and s["map"] == fam]
            for s in recs:
                cells.setdefault(s["agents"], s.get("published") or {})
            pts = sorted((s["agents"], s["sr"]) for s in recs)
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, marker="o", label=lab, color=f"C{k}")
        for j, method in enumerate(METHODS):
            pts = sorted((a, pub[method]["sr"]) for a, pub in cells.items() if method in pub)
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(
                    xs,
                    ys,
                    linestyle="--",
                    marker=".",
                    label=LABELS[method],
                    color=f"C{len(labels) + j}",
                    alpha=0.8,
                )
        ax.set_title(f"POGEMA {fam}")
        ax.set_xlabel("agents")
        ax.set_ylabel("success rate (CSR)")
        ax.set_ylim(-0.02, 1.05)
    _save(fig, axes, path)
    plt.close(fig)


def _save(fig: Any, axes: Any, path: Path) -> None:
    """One legend under the panels (none cover the data), then write the PNG."""
    handles, labels = [], []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    rows = -(-len(labels) // 4)
    fig.legend(
        handles,
        labels,
        loc="lower center",
        ncol=min(len(labels), 4),
        fontsize="small",
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0.05 + 0.06 * rows, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def plot_results(paths: list[str | Path], out: str | Path) -> list[Path]:
    """Draw every figure the results allow into `out`; returns the files written."""
    from dpcn.eval.results import load_json

    plt = _pyplot()
    paths = [Path(p) for p in paths]
    results = [load_json(p) for p in paths]
    labels = _labels(results, paths)
    out = Path(out)
    written: list[Path] = []
    # The folder is made only once there is something to draw into it (_save).

    groups = _density_groups([r for r in results])
    if any(len(by_d) > 1 for by_d in groups.values()):
        groups = {g: by_d for g, by_d in groups.items() if len(by_d) > 1}
        for key, ylabel, name in (
            ("sr", "success rate", "sr_by_density.png"),
            ("et", "execution time per instance (s)", "et_by_density.png"),
        ):
            _bars(plt, groups, labels, key, ylabel, out / name)
            written.append(out / name)

    maps: list[str] = []
    for r in results:
        for s in r["settings"]:
            if s["kind"] == "benchmark" and s["map"] not in maps:
                maps.append(s["map"])
    if maps:
        panels = [
            (
                m,
                "sr",
                "success rate",
                [
                    [s for s in r["settings"] if s["kind"] == "benchmark" and s["map"] == m]
                    for r in results
                ],
            )
            for m in maps
        ]
        _lines(plt, panels, labels, out / "benchmark_sr.png")
        written.append(out / "benchmark_sr.png")

    # Your own map (`dpcn eval --map --scen --agents`): SR and EL/LB against agents.
    own: list[str] = []
    for r in results:
        for s in r["settings"]:
            if s["kind"] == "files" and s["map"] not in own:
                own.append(s["map"])
    for m in own:
        per_result = [
            [s for s in r["settings"] if s["kind"] == "files" and s["map"] == m] for r in results
        ]
        panels = [
            (m, "sr", "success rate", per_result),
            (m, "el_over_lb", "EL / lower bound", per_result),
        ]
        name = f"{Path(m).stem}_by_agents.png"
        _lines(plt, panels, labels, out / name)
        written.append(out / name)

    abl = [
        [s for s in r["settings"]] if r["config"]["suite"] == "ablation" else [] for r in results
    ]
    if any(abl):
        panels = [
            ("ablation: 40x40, 30% obstacles", "sr", "success rate", abl),
            ("ablation: 40x40, 30% obstacles", "el", "episode length", abl),
        ]
        _lines(plt, panels, labels, out / "ablation.png")
        written.append(out / "ablation.png")

    fams: list[str] = []
    for r in results:
        for s in r["settings"]:
            if s["kind"] == "pogema" and s["map"] not in fams:
                fams.append(s["map"])
    if fams:
        _pogema(plt, results, labels, fams, out / "pogema_sr.png")
        written.append(out / "pogema_sr.png")

    if not written:
        raise EvalError(
            "nothing to plot: the results hold no setting with several densities, no "
            "benchmark map, no ablation suite, no POGEMA family and no own-map eval "
            "(dpcn eval --map --scen --agents)"
        )
    return written

"""Animated pictures of an episode: SVG (SMIL, for any map size) and GIF (matplotlib +
pillow, for small maps and slides).

Agents are coloured discs, each goal a square ring in its agent's colour, obstacles dark
cells, and a timestep counter sits above the map. In lifelong MAPF the goals are given
per timestep: a ring jumps to the agent's next goal at the timestep it reaches one, and
the counter adds the goals reached so far (`goals k`). The SVG keeps one animation per agent
with keyframes only where its motion changes (starts, stops, turns), so a 600-agent
den520d episode stays a few MB and plays in any browser; the GIF draws every timestep
as a frame (T+1 frames) and suits maps up to about 100 x 100.
"""

from __future__ import annotations

import colorsys
from pathlib import Path
from typing import Any

import numpy as np

from dpcn.atomic import write_text, write_with

#: Seconds per timestep in both formats.
DEFAULT_STEP_S = 0.25
FREE, OBSTACLE, TEXT = "#ffffff", "#3a3a3a", "#222222"


def colours(n: int) -> list[str]:
    """n distinct-looking colours (golden-ratio hues), the same for a given n."""
    out = []
    for i in range(n):
        h = (i * 0.618033988749895) % 1.0
        r, g, b = colorsys.hsv_to_rgb(h, 0.75, 0.85 if i % 2 else 0.65)
        out.append(f"#{int(r * 255):02x}{int(g * 255):02x}{int(b * 255):02x}")
    return out


def _keyframes(xy: np.ndarray) -> np.ndarray:
    """Timesteps where a piecewise-linear path [T+1, 2] bends (first and last included)."""
    n = len(xy)
    if n <= 2:
        return np.arange(n)
    v = np.diff(xy, axis=0)
    bend = np.any(v[1:] != v[:-1], axis=1)
    return np.concatenate([[0], np.nonzero(bend)[0] + 1, [n - 1]])


def _goal_track(paths: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Goals as int [T+1, N, 2] (fixed goals repeated) and, for per-timestep goals,
    the goals reached up to each timestep, int [T+1] (an agent reaches one at t when it
    stands on the goal it held at t - 1); None for fixed goals."""
    goals = np.asarray(goals)
    if goals.ndim == 2:
        return np.broadcast_to(goals, paths.shape), None
    if goals.shape != paths.shape:
        raise ValueError(f"goals per timestep {goals.shape} do not match paths {paths.shape}")
    hit = np.all(paths[1:] == goals[:-1], axis=-1).sum(axis=1)
    return goals, np.concatenate([[0], np.cumsum(hit)])


def _obstacle_path(blocked: np.ndarray) -> str:
    """The obstacles as one SVG path of horizontal runs (one subpath per run)."""
    parts = []
    for r, row in enumerate(blocked):
        b = np.concatenate([[False], row, [False]]).astype(np.int8)
        d = np.diff(b)
        starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
        parts += [f"M{s} {r}h{e - s}v1h{s - e}z" for s, e in zip(starts, ends, strict=True)]
    return "".join(parts)


def write_svg(
    path: str | Path,
    blocked: np.ndarray,
    paths: np.ndarray,
    goals: np.ndarray,
    *,
    step_s: float = DEFAULT_STEP_S,
    trails: bool = False,
    title: str = "",
) -> None:
    """An SVG that plays the episode with SMIL (loops; 1 user unit = 1 cell).

    `blocked` bool [H, W]; `paths` int [T+1, N, 2] of (row, col); `goals` int [N, 2], or
    [T+1, N, 2] for goals that change (lifelong MAPF).
    `trails` draws each agent's whole route as a faint line under the discs.
    """
    blocked = np.asarray(blocked, bool)
    paths = np.asarray(paths)
    track, reached = _goal_track(paths, goals)
    h, w = blocked.shape
    steps, n = paths.shape[0], paths.shape[1]
    dur = max(steps, 1) * step_s
    col = colours(n)
    # Discs grow past a cell on big maps so that they stay visible at screen size.
    rad = 0.42 * max(1.0, max(h, w) / 128)
    head = max(1.6, max(h, w) / 40)  # room above the map for the counter
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 {-head} {w} {h + head}" '
        f'width="{min(1000, max(400, 6 * w))}" shape-rendering="geometricPrecision">',
        f"<title>{title or 'dpcn episode'}</title>",
        f'<rect x="0" y="0" width="{w}" height="{h}" fill="{FREE}" stroke="#999" '
        'stroke-width="0.1"/>',
        f'<path d="{_obstacle_path(blocked)}" fill="{OBSTACLE}"/>',
    ]
    side = rad / 0.42 * 0.7
    for i in range(n):
        r, c = track[0, i].tolist()
        ring = (
            f'<rect x="{c + 0.5 - side / 2:.4g}" y="{r + 0.5 - side / 2:.4g}" '
            f'width="{side:.3g}" height="{side:.3g}" fill="none" stroke="{col[i]}" '
            f'stroke-width="{side / 5:.3g}"'
        )
        change = np.nonzero(np.any(track[1:, i] != track[:-1, i], axis=1))[0] + 1
        if len(change) == 0:
            out.append(ring + "/>")
            continue
        # The ring jumps (discrete) at each timestep the agent's goal changes.
        keys = np.concatenate([[0], change])
        times = ";".join(f"{k / steps:.6g}" for k in keys)
        values = ";".join(f"{cc - c:g} {rr - r:g}" for rr, cc in track[keys, i].tolist())
        out.append(
            ring + f'><animateTransform attributeName="transform" type="translate" '
            f'dur="{dur}s" repeatCount="indefinite" keyTimes="{times}" values="{values}" '
            'calcMode="discrete"/></rect>'
        )
    if trails:
        for i in range(n):
            pts = " ".join(f"{c + 0.5},{r + 0.5}" for r, c in paths[:, i].tolist())
            out.append(
                f'<polyline points="{pts}" fill="none" stroke="{col[i]}" '
                'stroke-width="0.15" stroke-opacity="0.35"/>'
            )
    for i in range(n):
        xy = paths[:, i, ::-1] + 0.5  # (x, y) = (col, row) of the cell centre
        keys = _keyframes(xy)
        x0, y0 = xy[0].tolist()
        if len(keys) < 2:
            out.append(f'<circle cx="{x0}" cy="{y0}" r="{rad:.3g}" fill="{col[i]}"/>')
            continue
        # Timestep t sits at t / steps of the loop, the counter's slot; the last
        # position holds through the final slot.
        times = ";".join(f"{k / steps:.6g}" for k in keys) + ";1"
        moved = xy[keys].tolist() + [xy[-1].tolist()]
        values = ";".join(f"{x - x0:g} {y - y0:g}" for x, y in moved)
        out.append(
            f'<circle cx="{x0}" cy="{y0}" r="{rad:.3g}" fill="{col[i]}">'
            f'<animateTransform attributeName="transform" type="translate" dur="{dur}s" '
            f'repeatCount="indefinite" keyTimes="{times}" values="{values}" '
            'calcMode="linear"/></circle>'
        )
    # The counter: one text per timestep, shown during its own slot of the loop (the
    # first one also without SMIL, so static renderers show t = 0).
    size = head * 0.7
    for t in range(steps):
        a, b = t / steps, (t + 1) / steps
        if t == 0:
            vals, keys_t = "1;0", f"0;{b:.6g}"
        elif t == steps - 1:
            vals, keys_t = "0;1", f"0;{a:.6g}"
        else:
            vals, keys_t = "0;1;0", f"0;{a:.6g};{b:.6g}"
        out.append(
            f'<text x="0.2" y="{-head * 0.25:.3g}" font-size="{size:.3g}" '
            f'font-family="monospace" fill="{TEXT}" opacity="{int(t == 0)}">'
            f"t = {t}/{steps - 1}   agents {n}"
            + ("" if reached is None else f"   goals {reached[t]}")
            + f'<animate attributeName="opacity" dur="{dur}s" repeatCount="indefinite" '
            f'calcMode="discrete" keyTimes="{keys_t}" values="{vals}"/></text>'
        )
    out.append("</svg>")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    # Atomic: a full disk leaves no partial SVG, and the error names `path`.
    write_text(path, "\n".join(out) + "\n")


def _figure(blocked: np.ndarray, goals: np.ndarray, n: int, max_px: int = 640) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    h, w = blocked.shape
    cell_px = max(2.0, min(24.0, max_px / max(h, w)))
    dpi = 100
    fig = plt.figure(figsize=(w * cell_px / dpi, (h * cell_px + 28) / dpi), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, h * cell_px / (h * cell_px + 28)))
    ax.imshow(
        blocked.astype(np.uint8),
        cmap=ListedColormap([FREE, OBSTACLE]),
        vmin=0,
        vmax=1,
        interpolation="nearest",
        extent=(0, w, h, 0),
    )
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_axis_off()
    col = colours(n)
    pt = cell_px * 72 / dpi  # one cell in points
    goals = np.asarray(goals)
    rings = ax.scatter(
        goals[:, 1] + 0.5,
        goals[:, 0] + 0.5,
        s=(0.75 * pt) ** 2,
        marker="s",
        facecolors="none",
        edgecolors=col,
        linewidths=max(0.5, 0.12 * pt),
    )
    return fig, ax, col, pt, rings


def write_gif(
    path: str | Path,
    blocked: np.ndarray,
    paths: np.ndarray,
    goals: np.ndarray,
    *,
    step_s: float = DEFAULT_STEP_S,
    trails: bool = False,
    trail_len: int = 8,
    max_px: int = 640,
) -> int:
    """A GIF with one frame per timestep (T+1 frames); returns the frame count.

    `trails` draws each agent's last `trail_len` moves as a fading line."""
    from matplotlib.collections import LineCollection
    from PIL import Image

    blocked = np.asarray(blocked, bool)
    paths = np.asarray(paths)
    track, reached = _goal_track(paths, goals)
    steps, n = paths.shape[0], paths.shape[1]
    fig, ax, col, pt, rings = _figure(blocked, track[0], n, max_px)
    xy = paths[:, :, ::-1] + 0.5
    discs = ax.scatter(xy[0, :, 0], xy[0, :, 1], s=(0.85 * pt) ** 2, c=col, zorder=3)
    counter = fig.text(0.01, 0.99, "", va="top", ha="left", family="monospace", fontsize=11)
    lines = None
    if trails:
        lines = LineCollection([], colors=col, linewidths=max(0.5, 0.2 * pt), alpha=0.5)
        ax.add_collection(lines)
    frames = []
    for t in range(steps):
        discs.set_offsets(xy[t])
        text = f"t = {t}/{steps - 1}   agents {n}"
        if reached is not None:
            rings.set_offsets(track[t, :, ::-1] + 0.5)
            text += f"   goals {reached[t]}"
        counter.set_text(text)
        if lines is not None:
            seg = xy[max(0, t - trail_len) : t + 1].transpose(1, 0, 2)
            lines.set_segments(list(seg))
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        # Palette frames keep memory at one byte a pixel for long episodes.
        frames.append(Image.fromarray(rgba[:, :, :3]).quantize(colors=255, method=2))
    import matplotlib.pyplot as plt

    plt.close(fig)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_with(
        path,
        lambda fh: frames[0].save(
            fh,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=int(step_s * 1000),
            loop=0,
            disposal=1,
        ),
    )
    return len(frames)


def animate(
    path: str | Path,
    blocked: np.ndarray,
    paths: np.ndarray,
    goals: np.ndarray,
    *,
    step_s: float = DEFAULT_STEP_S,
    trails: bool = False,
    title: str = "",
) -> None:
    """Write `path` as SVG or GIF by its suffix.

    Raises:
        ValueError: another suffix.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".svg":
        write_svg(path, blocked, paths, goals, step_s=step_s, trails=trails, title=title)
    elif suffix == ".gif":
        write_gif(path, blocked, paths, goals, step_s=step_s, trails=trails)
    else:
        raise ValueError(f"--animate {path}: expected a .svg or .gif file, got {suffix!r}")


__all__ = ["animate", "colours", "write_gif", "write_svg"]

"""The paper's DPCN figures (Tables D2/D3, Fig. D3), keyed by setting name."""

from __future__ import annotations

_EL = {
    (32, 30): (41.60, 44.32, 58.98),
    (64, 40): (59.49, 62.04, 84.56),
    (128, 40): (63.91, 67.09, 121.50),
    (256, 100): (164.80, 169.42, 201.52),
}
_TM = {
    (32, 30): (650.67, 692.81, 941.55),
    (64, 40): (1748.93, 1854.17, 2456.18),
    (128, 40): (3606.90, 3916.51, 6016.00),
    (256, 100): (17367.72, 17987.0, 21763.91),
}
_DENS = (0, 15, 30)

# paper-random setting name -> {"el": ..., "tm": ...}
PAPER_RANDOM: dict[str, dict[str, float]] = {
    f"{a}a_{s}x{s}_d{d:02d}": {"el": _EL[(a, s)][k], "tm": _TM[(a, s)][k]}
    for (a, s) in _EL
    for k, d in enumerate(_DENS)
}

# Largest team DPCN completed per benchmark map (Fig. D3).
PAPER_BENCHMARK_MAX_AGENTS: dict[str, int] = {
    "room-32-32-4": 200,
    "ht_chantry": 600,
    "warehouse-10-20-10-2-2": 850,
}


def reference(setting: str) -> dict[str, float] | None:
    """The paper's DPCN EL/TM for a setting with a Table D2/D3 configuration (any suite:
    ablation's 64 and 128 agents at 30% share it), else None."""
    return PAPER_RANDOM.get(setting)

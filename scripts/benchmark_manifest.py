"""Write python/dpcn/benchmark_files.json: the files `dpcn maps get` downloads, where
each comes from, and its SHA-256, computed from local copies of the benchmark folders.

    python scripts/benchmark_manifest.py POGEMA_DIR MOVINGAI_DIR

POGEMA_DIR is the POGEMA benchmark as `dpcn maps get pogema` lays it out (its per-family
folders, published/, published-lifelong/, LICENSE); MOVINGAI_DIR holds the MovingAI
files flat (<map>.map, <map>-random-N.scen). Run it only on copies checked against their
sources (for POGEMA: each file's git blob hash at the pinned commit).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

POGEMA_COMMIT = "c5dd4fd55499de9fefec4d2033f4c027aece86fd"
MAPF_GPT_COMMIT = "dc8ddf26f89901da77024fca7036a0eb48b27faa"
POGEMA_BASE = (
    f"https://raw.githubusercontent.com/Cognitive-AI-Systems/pogema-benchmark/{POGEMA_COMMIT}"
)
MAPF_GPT_BASE = (
    f"https://raw.githubusercontent.com/Cognitive-AI-Systems/MAPF-GPT-DDG/{MAPF_GPT_COMMIT}"
)
MOVINGAI_BASE = "https://movingai.com/benchmarks/mapf"
MOVINGAI_MAPS = ("room-32-32-4", "ht_chantry", "warehouse-10-20-10-2-2")
MAPF_GPT_METHODS = ("MAPF-GPT-DDG-2M", "MAPF-GPT-85M", "MAPF-GPT-2M", "EPH")


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def pogema_url(rel: str) -> str:
    parts = rel.split("/")
    if parts[0] == "LICENSE":
        return f"{POGEMA_BASE}/LICENSE"
    if parts[0] == "published":
        if Path(parts[-1]).stem in MAPF_GPT_METHODS:
            return f"{MAPF_GPT_BASE}/{'/'.join(parts[1:])}"
        return f"{POGEMA_BASE}/raw_data_MAPF/{'/'.join(parts[1:])}"
    if parts[0] == "published-lifelong":
        return f"{POGEMA_BASE}/raw_data_LMAPF/{'/'.join(parts[1:])}"
    return f"{POGEMA_BASE}/algorithms/experiments/{rel}"


def main(pogema: Path, movingai: Path) -> None:
    files = sorted(
        p.relative_to(pogema).as_posix()
        for p in pogema.rglob("*")
        if p.is_file() and p.name != "README.md"
    )
    pogema_files = [
        {"path": rel, "url": pogema_url(rel), "sha256": sha256(pogema / rel)} for rel in files
    ]
    maps = [f"{m}.map" for m in MOVINGAI_MAPS]
    scens = [f"{m}-random-{i}.scen" for m in MOVINGAI_MAPS for i in range(1, 26)]
    movingai_files = [
        {"path": name, "zip": f"{MOVINGAI_BASE}/{zip_name}", "sha256": sha256(movingai / name)}
        for zip_name, names in (("mapf-map.zip", maps), ("mapf-scen-random.zip", scens))
        for name in names
    ]
    manifest = {
        "pogema": {
            "folder": "pogema-benchmark",
            "source": "github.com/Cognitive-AI-Systems/pogema-benchmark at "
            f"{POGEMA_COMMIT} (Apache-2.0) and the metrics branch of "
            f"github.com/Cognitive-AI-Systems/MAPF-GPT-DDG at {MAPF_GPT_COMMIT} (MIT)",
            "files": pogema_files,
        },
        "movingai": {
            "folder": "mapf-benchmark",
            "source": "the MovingAI MAPF benchmark (movingai.com/benchmarks/mapf): the maps and "
            "random scenarios of " + ", ".join(MOVINGAI_MAPS),
            "files": movingai_files,
        },
    }
    out = Path(__file__).resolve().parents[1] / "python" / "dpcn" / "benchmark_files.json"
    out.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {out}: {len(pogema_files)} POGEMA files, {len(movingai_files)} MovingAI files")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(Path(sys.argv[1]), Path(sys.argv[2]))

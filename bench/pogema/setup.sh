#!/usr/bin/env bash
# Separate venv for the POGEMA baseline: pogema pins an old numpy that must not
# leak into the project's own .venv. Idempotent; a no-op when already installed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="$ROOT/.venv-pogema"
POGEMA_VERSION="1.4.0"

if [ ! -x "$VENV/bin/python" ]; then
    echo "[setup] creating venv $VENV"
    python3 -m venv "$VENV"
else
    echo "[setup] venv exists: $VENV"
fi

# Skip pip entirely when the pinned version is already there (keeps reruns fast).
have="$("$VENV/bin/python" -c 'import importlib.metadata as m; print(m.version("pogema"))' 2>/dev/null || true)"
if [ "$have" = "$POGEMA_VERSION" ]; then
    echo "[setup] pogema $have already installed"
else
    echo "[setup] installing pogema==$POGEMA_VERSION (found: '${have:-none}')"
    "$VENV/bin/python" -m pip install --disable-pip-version-check "pogema==$POGEMA_VERSION"
fi
# instances.py reads the benchmark's YAML files with PyYAML, as pogema-toolbox does.
if ! "$VENV/bin/python" -c 'import yaml' 2>/dev/null; then
    "$VENV/bin/python" -m pip install --disable-pip-version-check pyyaml
fi
"$VENV/bin/python" -c 'import pogema, numpy; print("[setup] ok: pogema", pogema.__version__, "numpy", numpy.__version__)'

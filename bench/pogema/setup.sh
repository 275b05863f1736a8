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
# pogema-toolbox runs dpcn's planners through its own evaluation (dpcn.pogema_toolbox,
# toolbox_eval.py); it brings PyYAML, which instances.py reads the benchmark's files with.
# dpcn itself is imported from the checkout (PYTHONPATH=python) and needs rich there.
TOOLBOX_VERSION="0.1.1"
have_tb="$("$VENV/bin/python" -c 'import importlib.metadata as m; print(m.version("pogema-toolbox"))' 2>/dev/null || true)"
if [ "$have_tb" != "$TOOLBOX_VERSION" ] || ! "$VENV/bin/python" -c 'import rich' 2>/dev/null; then
    echo "[setup] installing pogema-toolbox==$TOOLBOX_VERSION and rich (found: '${have_tb:-none}')"
    "$VENV/bin/python" -m pip install --disable-pip-version-check \
        "pogema==$POGEMA_VERSION" "pogema-toolbox==$TOOLBOX_VERSION" rich
fi
"$VENV/bin/python" -c 'import pogema, numpy, pogema_toolbox.evaluator; print("[setup] ok: pogema", pogema.__version__, "numpy", numpy.__version__, "pogema-toolbox '"$TOOLBOX_VERSION"'")'

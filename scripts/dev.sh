#!/usr/bin/env bash
# One entry point for a fresh machine: set everything up, then run the main job or
# every test.
#   bash scripts/dev.sh run    set up, then `dpcn eval --suite quick` (the full planner)
#   bash scripts/dev.sh test   set up, then cargo test, lints, and pytest
# Set-up is idempotent and fast when nothing changed: the virtualenv is reused, pip
# runs only when scripts/requirements.txt changes, and the extension is rebuilt only
# when a Rust or build file changes.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=${DPCN_VENV:-$ROOT/.venv}
PY=${PYTHON:-python3}

say() { printf '\033[1m[dev]\033[0m %s\n' "$*"; }
# "done in N s" after a long step, so a first run says where its minutes went.
took() { say "  done in $(( $(date +%s) - $1 )) s"; }

need() {
    command -v "$1" >/dev/null 2>&1 || { echo "error: '$1' not found. $2" >&2; exit 1; }
}

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }

setup() {
    need "$PY" "Install Python 3.10 or newer."
    need cargo "Install Rust (rustup.rs)."
    "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 10))' \
        || { echo "error: Python 3.10+ is needed, found $("$PY" --version)" >&2; exit 1; }
    if [ ! -x "$VENV/bin/python" ]; then
        say "creating virtualenv $VENV"
        "$PY" -m venv "$VENV"
    fi
    local deps
    deps=$(hash_of scripts/requirements.txt)
    if [ ! -f "$VENV/.dpcn-deps-$deps" ]; then
        say "installing Python packages from scripts/requirements.txt (torch is large: 3-5 minutes"
        say "  the first time, seconds from pip's cache; quiet while it works)"
        local t0; t0=$(date +%s)
        "$VENV/bin/python" -m pip install -q --upgrade pip
        "$VENV/bin/python" -m pip install -q -r scripts/requirements.txt
        rm -f "$VENV"/.dpcn-deps-*
        touch "$VENV/.dpcn-deps-$deps"
        took "$t0"
    fi
    local src
    src=$(find crates -name '*.rs' -o -name Cargo.toml | sort | xargs cat Cargo.toml Cargo.lock pyproject.toml 2>/dev/null | sha256sum | cut -c1-16)
    if [ ! -f "$VENV/.dpcn-build-$src" ] || ! "$VENV/bin/python" -c 'import dpcn._core' 2>/dev/null; then
        say "building the Rust extension (release; about 5 minutes the first time on 2 cores,"
        say "  cargo prints each crate it compiles)"
        local t0; t0=$(date +%s)
        # pip, run by maturin for the package's dependencies, lists every one it already
        # has: set-up installed them above, so those lines say nothing.
        VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" "$VENV/bin/maturin" develop --release -q 2>&1 \
            | grep -v "Requirement already satisfied" || true
        "$VENV/bin/python" -c 'import dpcn._core' \
            || { echo "error: the extension did not build (see above)" >&2; exit 1; }
        rm -f "$VENV"/.dpcn-build-*
        touch "$VENV/.dpcn-build-$src"
        took "$t0"
    fi
}

run_tests() {
    say "cargo test (core)"
    cargo test --release -p dpcn-core
    local maps=${DPCN_MAPS:-$ROOT/../shared/mapf-benchmark}
    if [ -d "$maps" ]; then
        say "cargo test: the MovingAI benchmark files ($maps)"
        DPCN_MAPS="$maps" cargo test --release -p dpcn-core --test movingai_files -- --ignored
    elif [ -n "${CI:-}" ]; then
        echo "error: CI needs the MovingAI benchmark at $maps (or DPCN_MAPS)" >&2
        return 1
    else
        say "SKIPPED: the MovingAI benchmark files are not at $maps (set DPCN_MAPS)"
    fi
    say "lints: cargo fmt, cargo clippy, ruff"
    cargo fmt --all -- --check
    PYO3_PYTHON="$VENV/bin/python" cargo clippy --release --workspace --all-targets -- -D warnings
    "$VENV/bin/ruff" check python tests bench
    "$VENV/bin/ruff" format --check python tests bench
    if [ -d "$ROOT/../shared/pogema-benchmark" ] || [ -n "${DPCN_POGEMA:-}" ]; then
        # The POGEMA loader is checked against pogema itself (its own virtualenv: it pins
        # an old numpy); without it those tests skip and say so.
        say "pogema 1.4.0 in .venv-pogema (bench/pogema/setup.sh; seconds when present)"
        bash bench/pogema/setup.sh > /dev/null \
            || say "SKIPPED: pogema could not be installed; its comparison tests will skip"
    fi
    say "pytest"
    local rc=0
    "$VENV/bin/python" -m pytest -q "$@" || rc=$?
    # pytest's 5 means no test was collected: a broken suite, not a pass.
    return $rc
}

case "${1:-}" in
    run)
        shift
        setup
        say "dpcn eval --suite quick"
        exec "$VENV/bin/dpcn" eval --suite quick "$@"
        ;;
    test)
        shift
        setup
        run_tests "$@"
        ;;
    setup)
        setup
        ;;
    *)
        echo "usage: bash scripts/dev.sh run|test|setup" >&2
        exit 2
        ;;
esac

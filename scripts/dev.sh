#!/usr/bin/env bash
# One entry point for a fresh machine: set everything up, then run the main job or
# every test.
#   bash scripts/dev.sh run    set up, then `dpcn eval --suite quick` (the full planner)
#   bash scripts/dev.sh test   set up, then cargo test, lints, and pytest
#   bash scripts/dev.sh bare   set up, then check a bare `pip install` (no torch) runs the
#                              planner's commands, and the plot extra its pictures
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

# A plain `pip install` as a user gets it: the built wheel in a fresh virtualenv, no
# extras. It must hold no torch and run the planner's commands; then the plot extra
# draws a GIF and a plot. About 2 minutes (two pip installs, the wheel from the build).
bare() {
    local dir; dir=$(mktemp -d)
    # shellcheck disable=SC2064  # expand now: $dir is local
    trap "rm -rf '$dir'" RETURN
    say "bare install (no extras): building the wheel"
    VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" "$VENV/bin/maturin" build --release -q \
        -o "$dir/wheels" 2>&1 | grep -v "Requirement already satisfied" || true
    local wheel; wheel=$(ls "$dir"/wheels/dpcn-*.whl)
    "$PY" -m venv "$dir/venv"
    "$dir/venv/bin/python" -m pip install -q "$wheel"
    if "$dir/venv/bin/python" -c 'import torch' 2>/dev/null; then
        echo "error: a bare install of dpcn pulled in torch" >&2
        return 1
    fi
    (
        set -e
        cd "$dir"
        export PATH="$dir/venv/bin:$PATH"
        say "bare install: dpcn eval --suite quick, solve with each shield, validate, rollout"
        dpcn eval --suite quick --quiet --json quick.json > /dev/null
        dpcn instances export --map random:20x20:0.2 --agents 16 --count 1 --out inst > /dev/null
        local m=inst/random-20x20-0.2-a16-s0-0000
        for shield in $(python -c 'from dpcn import _core; print(*_core.SHIELDS)'); do
            dpcn solve --map $m.map --scen $m.scen --agents 16 --shield "$shield" \
                --out "plan-$shield.txt" > /dev/null
            dpcn validate --map $m.map --scen $m.scen "plan-$shield.txt" > /dev/null
        done
        dpcn rollout --map random:20x20:0.2 --agents 8 --envs 2 --episodes 4 > /dev/null
        dpcn eval --map $m.map --scen $m.scen --agents 8,16 --quiet --json own.json > /dev/null
        # what needs an extra says which, with exit code 2 (not a traceback)
        local rc=0
        dpcn train intention --out runs 2> err.txt || rc=$?
        [ "$rc" = 2 ] && grep -q "pip install 'dpcn\[train\]'" err.txt \
            || { cat err.txt >&2; echo "error: dpcn train without torch: exit $rc" >&2; exit 1; }
        say "bare install + [plot]: dpcn solve --animate x.gif, dpcn plot"
        python -m pip install -q "$wheel[plot]"
        dpcn solve --map $m.map --scen $m.scen --agents 16 --animate x.gif > /dev/null
        dpcn plot quick.json own.json --out plots > /dev/null
        [ -s x.gif ] && ls plots/*.png > /dev/null
    )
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
    bare)
        setup
        bare
        ;;
    *)
        echo "usage: bash scripts/dev.sh run|test|setup|bare" >&2
        exit 2
        ;;
esac

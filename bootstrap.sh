#!/usr/bin/env bash
# One entry point for the quick start (README): set up (idempotent), then run.
#   bash bootstrap.sh toy    -> set up, then run the pipeline on the default toy scene
#   bash bootstrap.sh setup  -> set up only (the tests: bash bootstrap.sh setup && .venv/bin/python -m pytest)
set -euo pipefail
cd "$(dirname "$0")"
VENV=.venv

setup() {
    # LLVM >= 16 for Mitsuba's llvm variant (LLVM 15 aborts the process on the first render).
    if command -v apt-get >/dev/null && ! ls /usr/lib/*/libLLVM*.so* 2>/dev/null | grep -qE 'LLVM-?(1[6-9]|2[0-9])'; then
        SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
        $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libllvm19 \
            || echo "warning: could not install libllvm19; Mitsuba falls back to scalar_rgb (slower)" >&2
    fi
    [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
    if ! "$VENV/bin/python" -c "import hybridscene, snakemake, pycolmap, mitsuba, pytest" 2>/dev/null \
        || [ pyproject.toml -nt "$VENV/.installed" ]; then
        "$VENV/bin/python" -m pip install -q --upgrade pip
        "$VENV/bin/python" -m pip install -q -e ".[test]"
        touch "$VENV/.installed"
    fi
}

case "${1:-}" in
    setup) setup ;;
    toy) setup; shift; exec "$VENV/bin/snakemake" --cores "${CORES:-2}" "$@" ;;
    *) echo "usage: bash bootstrap.sh {toy|setup} [extra args]" >&2; exit 2 ;;
esac

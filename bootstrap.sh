#!/usr/bin/env bash
# One entry point for the quick start (README): set up (idempotent), then run.
#   bash bootstrap.sh toy    -> set up, then run the pipeline on the default toy scene
#   bash bootstrap.sh setup  -> set up only (the tests: bash bootstrap.sh setup && .venv/bin/python -m pytest)
#   bash bootstrap.sh chromium -> optional: Debian's chromium, for the test that opens the HTML report as a page
set -euo pipefail
cd "$(dirname "$0")"
VENV=.venv

say() { echo "bootstrap: $*"; }

SUDO=""
if [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null; then SUDO="sudo"; fi
APT_UPDATED=""
apt_install() {  # apt_install PACKAGE: apt-get update (once per run), then install; non-zero on failure
    command -v apt-get >/dev/null || return 1
    if [ -z "$APT_UPDATED" ]; then
        $SUDO apt-get update -qq || return 1
        APT_UPDATED=1
    fi
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$1" >/dev/null
}

llvm_present() {  # a libLLVM >= 16 in the system library folders (libLLVM-19.so, libLLVM.so.19.1, ...)
    local f re='^libLLVM(-|\.so\.)(1[6-9]|[2-9][0-9])(\.|$)'
    for f in /usr/lib/*/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so*; do
        [[ "$(basename "$f")" =~ $re ]] && return 0
    done
    return 1
}

setup_llvm() {
    # LLVM >= 16 for Mitsuba's llvm variant (LLVM 15 aborts the process on the first render).
    if llvm_present; then
        say "skipped LLVM: a libLLVM >= 16 is present"
        return
    fi
    if ! command -v apt-get >/dev/null; then
        say "skipped LLVM: no apt-get; install LLVM >= 16 yourself, else Mitsuba falls back to scalar_rgb (slower)"
        return
    fi
    $SUDO apt-get update -qq && APT_UPDATED=1 || true  # the candidates below need fresh package lists
    local v candidate
    for v in 19 18 17 16; do  # newest first
        candidate=$(apt-cache policy "libllvm$v" 2>/dev/null | awk '/Candidate:/ {print $2}')
        if [ -n "$candidate" ] && [ "$candidate" != "(none)" ]; then
            if apt_install "libllvm$v"; then
                say "installed libllvm$v $candidate (apt) for Mitsuba's llvm_ad_rgb variant"
            else
                say "warning: could not install libllvm$v; Mitsuba falls back to scalar_rgb (slower)" >&2
            fi
            return
        fi
    done
    say "warning: apt offers none of libllvm19..16; Mitsuba falls back to scalar_rgb (slower)" >&2
}

setup_venv() {
    if [ -x "$VENV/bin/python" ]; then
        say "skipped venv: $VENV exists"
        return
    fi
    if ! python3 -m venv "$VENV" 2>/dev/null; then
        rm -rf "$VENV"  # a half-made venv (Debian's python3 without ensurepip)
        apt_install python3-venv || { say "error: python3 -m venv failed and python3-venv could not be installed" >&2; exit 1; }
        say "installed python3-venv (apt): python3 -m venv had failed"
        python3 -m venv "$VENV"
    fi
    say "created $VENV"
}

setup_packages() {
    if "$VENV/bin/python" -c "import hybridscene, snakemake, pycolmap, mitsuba, pytest" 2>/dev/null \
        && [ ! pyproject.toml -nt "$VENV/.installed" ]; then
        say "skipped pip install: $VENV is up to date with pyproject.toml"
        return
    fi
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q -e ".[test]"
    touch "$VENV/.installed"
    say "installed the project and its dependencies into $VENV (pip install -e .[test])"
}

setup() {
    setup_llvm
    setup_venv
    setup_packages
}

setup_chromium() {
    # Optional: a headless browser for tests/test_report.py (it skips, with the reason, without one).
    local c
    for c in chromium chromium-browser google-chrome; do
        if command -v "$c" >/dev/null; then
            say "skipped chromium: $(command -v "$c") is present"
            return
        fi
    done
    if apt_install chromium; then
        say "installed chromium (apt) for the test that opens the HTML report as a page"
    else
        say "warning: could not install chromium (apt); tests/test_report.py skips its page checks" >&2
    fi
}

report_scenes() {  # the scenes of the Snakemake targets in "$@" (results/<scene>/...), else toy; none for a dry run
    local a scenes=()
    for a in "$@"; do
        case "$a" in
            -n|-n*|--dry-run|--dryrun|--unlock|--lint*|--list*|--summary|--detailed-summary) return ;;
            results/*/*) a=${a#results/}; scenes+=("${a%%/*}") ;;
        esac
    done
    [ ${#scenes[@]} -eq 0 ] && scenes=(toy)
    printf '%s\n' "${scenes[@]}" | sort -u
}

write_report() {  # write_report SCENE: Snakemake's HTML report over what exists of the scene (rules/report.smk)
    local contents="results/$1/report/contents.md"
    "$VENV/bin/snakemake" --cores "${CORES:-2}" "$contents"
    "$VENV/bin/snakemake" --report "results/$1/report.html" "$contents"
    say "wrote results/$1/report.html (the scene's report: open it in a browser)"
}

case "${1:-}" in
    setup) setup ;;
    chromium) setup_chromium ;;
    toy)
        setup
        shift
        "$VENV/bin/snakemake" --cores "${CORES:-2}" "$@"
        scenes=$(report_scenes "$@")
        [ -n "$scenes" ] || say "skipped the report: a dry run or maintenance command"
        for scene in $scenes; do
            write_report "$scene"
        done
        ;;
    *) echo "usage: bash bootstrap.sh {toy|setup|chromium} [extra args]" >&2; exit 2 ;;
esac

#!/usr/bin/env bash
# The project's two commands (see README.md):
#   ./nifty.sh demo   set everything up, then run the main job on the built-in defaults
#                     (core, then the same through the Blender add-on, headless)
#   ./nifty.sh test   set everything up (.venv/ and .venv-bpy5/), then run the test suite
#   ./nifty.sh smoke-bpy5   set up .venv-bpy5/ (bpy 5.0 wheel), then smoke-test the add-on on it
set -euo pipefail
cd "$(dirname "$0")"

setup() {
    local py="${PYTHON:-}"
    if [ -z "$py" ]; then
        if command -v python3.11 >/dev/null 2>&1; then py=python3.11; else py=python3; fi
    fi
    if [ ! -x .venv/bin/python ]; then
        "$py" -m venv .venv
    fi
    # Reinstall only when the pinned dependencies change.
    local stamp=".venv/.installed-$(sha256sum pyproject.toml | cut -c1-16)"
    if [ ! -f "$stamp" ]; then
        .venv/bin/python -m pip install -q --upgrade pip
        # The CPU build of torch lies on local disk on our machines (PIP_FIND_LINKS).
        local links=()
        if [ -d /opt/wheels ]; then links=(--find-links /opt/wheels); fi
        .venv/bin/python -m pip install -q "${links[@]}" -e ".[test]"
        rm -f .venv/.installed-*
        touch "$stamp"
    fi
    # pip compiles what it installs, not the sources of an editable install: compile
    # core's and the add-on's here (0.4 s once, then only what changed), so that every
    # run reads Python's bytecode cache even where PYTHONDONTWRITEBYTECODE is set
    # (compiling core costs python -m core sample 0.07 s a run; issue 18). Not fatal: a
    # read-only checkout, or a file that does not compile, is the tests' to report
    .venv/bin/python -m compileall -q core nifty_blender >&2 \
        || echo "nifty.sh: could not compile all of core and nifty_blender; continuing (they compile as they import)" >&2
}

# The Blender 5.0 smoke test's own venv: the same pinned core dependencies as .venv
# (pyproject.toml, without the test extra) plus this bpy wheel.
BPY5_VERSION=5.0.1

setup_bpy5() {
    local py="${PYTHON:-}"
    if [ -z "$py" ]; then
        if command -v python3.11 >/dev/null 2>&1; then py=python3.11; else py=python3; fi
    fi
    if [ ! -x .venv-bpy5/bin/python ]; then
        "$py" -m venv .venv-bpy5
    fi
    # Reinstall only when the pinned dependencies (or the bpy pin) change.
    local stamp=".venv-bpy5/.installed-$( (cat pyproject.toml; echo "bpy==$BPY5_VERSION") | sha256sum | cut -c1-16)"
    if [ ! -f "$stamp" ]; then
        .venv-bpy5/bin/python -m pip install -q --upgrade pip
        local links=()
        if [ -d /opt/wheels ]; then links=(--find-links /opt/wheels); fi
        .venv-bpy5/bin/python -m pip install -q "${links[@]}" -e . "bpy==$BPY5_VERSION"
        rm -f .venv-bpy5/.installed-*
        touch "$stamp"
    fi
}

case "${1:-}" in
    demo)
        # setup installs the test extra too, and with it bpy (Blender as a Python
        # module, pinned in pyproject.toml): the demo's Blender half needs it.
        setup
        shift
        # 1. core alone: a sit and a lift on the shipped weights -> out/demo/*.npz, *.bvh, demo.png
        .venv/bin/python -m core demo "$@"
        # 2. the same through the add-on in Blender (headless): the demo scene, Generate
        #    Sit / Generate Lift -> out/demo/demo_scene.blend, blender_{sit,lift}.png (frames)
        #    and blender_{sit,lift}_preview.png (the viewport preview of the candidates)
        exec .venv/bin/python tools/demo_blender.py "$@"
        ;;
    test)
        setup
        # The Blender 5.0 smoke test (tests/addon/test_bpy5_smoke.py) runs in .venv-bpy5/:
        # ~75 s to make once (2 GB), then reused. NIFTY_NO_BPY5=1 leaves it out (skipped).
        if [ -z "${NIFTY_NO_BPY5:-}" ]; then setup_bpy5; fi
        shift
        exec .venv/bin/python -m pytest -q "$@"
        ;;
    smoke-bpy5)
        setup_bpy5
        shift
        exec .venv-bpy5/bin/python tools/bpy5_smoke.py "$@"
        ;;
    *)
        echo "usage: ./nifty.sh demo|test|smoke-bpy5 [args...]" >&2
        exit 2
        ;;
esac

#!/usr/bin/env bash
# Set up brdfkit on a Debian/Ubuntu machine with Python >= 3.9 (tested: Debian 12, 3.11):
#   - python3-venv when `python3 -m venv` is missing;
#   - a virtual environment in .venv with brdfkit installed (editable) and its test deps;
#   - a libLLVM that Dr.Jit 1.5 can use, chosen by trying each one found
#     (scripts/libllvm.sh); libllvm19 is installed when none passes (14 is refused,
#     15 aborts on every x86 CPU);
#   - with --test: Debian's chromium, for the browser test of the HTML report.
# Idempotent: a second run only checks.
set -euo pipefail
cd "$(dirname "$0")/.."

want_browser=0
[ "${1:-}" = "--test" ] && want_browser=1

PY=${PYTHON:-python3}
. scripts/apt.sh

# 1. The virtual environment.
if [ ! -x .venv/bin/python ]; then
    if ! "$PY" -m venv .venv 2>/dev/null; then
        rm -rf .venv
        echo "setup: python3 -m venv is missing; installing python3-venv"
        apt_install python3-venv
        "$PY" -m venv .venv
    fi
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
# The filter hides only setuptools' informational note that every meta-path-finder
# editable install prints (the scenes/ folder maps to brdfkit.data.scenes).
PYTHONWARNINGS="ignore:Editable installation" .venv/bin/python -m pip install -q -e '.[test]'
# Byte-compiled as pip compiles an installed package: an editable install leaves our
# sources uncompiled, and where PYTHONDONTWRITEBYTECODE is set (the standard machine
# image sets it) every process, each report worker included, would compile them
# again (0.2-0.3 s of CPU a process, docs/performance.md). A source changed later
# is compiled in memory, as before; its stale .pyc is never used.
.venv/bin/python -m compileall -q brdfkit mitsuba_plugins >/dev/null

# 2. A libLLVM that passes the probe (installs libllvm19 when none does).
bash scripts/libllvm.sh .venv/bin/python

# 3. A browser for the report test.
if [ "$want_browser" = 1 ] && ! command -v chromium >/dev/null 2>&1; then
    echo "setup: installing chromium (for the browser test of the HTML report)"
    apt_install chromium || echo "setup: chromium not installed; the browser test will be skipped" >&2
fi

.venv/bin/python -c "import brdfkit, mitsuba; print('setup: brdfkit', brdfkit.__version__, 'with Mitsuba', mitsuba.__version__, 'ready in .venv')"

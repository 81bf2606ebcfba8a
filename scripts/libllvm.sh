#!/usr/bin/env bash
# A libLLVM that Dr.Jit 1.5 can use, decided by trying each one (brdfkit.libllvm's probe:
# a child process compiles and runs a kernel with max/min/fma/select/gather/scatter-add).
# When none passes, install libllvm19 (Debian/Ubuntu) and probe again.
#   bash scripts/libllvm.sh PYTHON     (a Python that imports drjit and brdfkit)
# Prints one line per rejected library and the one in use.  Honours DRJIT_LIBLLVM_PATH
# (then nothing is installed: that path wins) and BRDFKIT_LIBLLVM_DIRS (folders to search).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${1:?usage: scripts/libllvm.sh PYTHON}
. scripts/apt.sh
probe() { "$PY" -c "import sys, brdfkit.libllvm as m; sys.exit(m.main())"; }

if probe; then exit 0; fi
if [ -n "${DRJIT_LIBLLVM_PATH:-}" ]; then
    echo "setup: DRJIT_LIBLLVM_PATH=$DRJIT_LIBLLVM_PATH fails; unset it or point it at LLVM 19 (15 and 16 abort)" >&2
    exit 1
fi
echo "setup: no libLLVM passes the probe; installing libllvm19"
apt_install libllvm19 || { echo "setup: could not install libllvm19" >&2; exit 1; }
probe || { echo "setup: still no libLLVM passes the probe after installing libllvm19" >&2; exit 1; }

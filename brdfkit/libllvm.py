"""Find a shared libLLVM that Dr.Jit 1.5's LLVM backend can use.

Dr.Jit loads libLLVM lazily, the first time an ``llvm_*`` variant is used, from
the path in ``DRJIT_LIBLLVM_PATH`` or from its own short list of names.  On a
Debian machine that list finds versions it cannot use:

* LLVM 14 is refused (Dr.Jit needs opaque pointers, LLVM >= 15);
* LLVM 15 aborts the whole process on AVX-512 machines while selecting
  instructions ("Cannot select: ... fminimum");
* LLVM 16 and newer work (Debian 12 ships ``libllvm19``, the tested choice).

:func:`find_libllvm` honours ``DRJIT_LIBLLVM_PATH`` when it is set (and refuses
a path that is missing or a version known to fail, rather than letting Dr.Jit
abort), otherwise it searches the usual library folders and picks the newest
usable version.  :func:`configure` writes the choice into the environment
before Dr.Jit's LLVM backend starts.
"""

import glob
import os
import platform
import re

from .errors import EnvironmentProblem

ENV_VAR = "DRJIT_LIBLLVM_PATH"

SEARCH_DIRS = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/opt/homebrew/opt/llvm/lib",
    "/usr/local/opt/llvm/lib",
)
SEARCH_GLOBS = ("libLLVM*.so*", "libLLVM*.dylib", "/usr/lib/llvm-*/lib/libLLVM*.so*")

FIX = (
    "Install a usable libLLVM (Debian/Ubuntu: `apt-get install libllvm19`) or point "
    f"{ENV_VAR} at one (LLVM 16 or newer), or use the CPU variant that needs no LLVM: "
    "brdfkit.set_variant('scalar_rgb') / --variant scalar_rgb (about 40x slower for "
    "the Python plugins, fine for debugging)."
)


def has_avx512():
    """True when the CPU advertises AVX-512F (Linux: /proc/cpuinfo)."""
    try:
        with open("/proc/cpuinfo") as f:
            return "avx512f" in f.read()
    except OSError:
        return False


def llvm_version(path):
    """Major LLVM version encoded in a library file name, or None.

    >>> llvm_version("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")
    15
    >>> llvm_version("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")
    19
    >>> llvm_version("/usr/lib/llvm-17/lib/libLLVM.so") is None
    False
    """
    name = os.path.basename(path)
    m = re.match(r"libLLVM-(\d+)", name) or re.match(r"libLLVM\.so\.(\d+)", name) \
        or re.match(r"libLLVM\.(\d+)", name)
    if m is None:
        m = re.search(r"llvm-(\d+)", path)
    return int(m.group(1)) if m else None


def why_unusable(version, avx512=None):
    """Reason Dr.Jit 1.5 cannot use this LLVM major version, or None if it can."""
    if version is None:
        return None
    if version < 15:
        return f"LLVM {version} is refused by Dr.Jit 1.5 (it needs LLVM 15 or newer)"
    if version == 15 and (has_avx512() if avx512 is None else avx512):
        return "LLVM 15 aborts Dr.Jit 1.5 on AVX-512 CPUs (\"Cannot select: fminimum\")"
    return None


def candidates(dirs=SEARCH_DIRS):
    """Every libLLVM file found, as (path, major version or None), newest first."""
    found = {}
    for d in dirs:
        for pattern in SEARCH_GLOBS[:2]:
            for p in glob.glob(os.path.join(d, pattern)):
                found.setdefault(os.path.realpath(p), p)
    for p in glob.glob(SEARCH_GLOBS[2]):
        found.setdefault(os.path.realpath(p), p)
    out = [(p, llvm_version(p) or llvm_version(real)) for real, p in found.items()]
    return sorted(out, key=lambda pv: (pv[1] or 0, pv[0]), reverse=True)


def find_libllvm(env=None, dirs=SEARCH_DIRS, avx512=None):
    """Path of a libLLVM Dr.Jit 1.5 can use.

    Raises :class:`~brdfkit.errors.EnvironmentProblem` naming the fix when there
    is none, or when ``DRJIT_LIBLLVM_PATH`` points at a missing file or a version
    known to fail.
    """
    env = os.environ if env is None else env
    given = env.get(ENV_VAR)
    if given:
        if not os.path.exists(given):
            raise EnvironmentProblem(f"{ENV_VAR}={given!r} does not exist. {FIX}")
        reason = why_unusable(llvm_version(given) or llvm_version(os.path.realpath(given)), avx512)
        if reason:
            raise EnvironmentProblem(f"{ENV_VAR}={given!r}: {reason}. {FIX}")
        return given
    rejected = []
    for path, version in candidates(dirs):
        reason = why_unusable(version, avx512)
        if reason is None:
            return path
        rejected.append(f"{path} ({reason})")
    seen = "; ".join(rejected) if rejected else f"none in {', '.join(dirs)}"
    raise EnvironmentProblem(
        f"No libLLVM usable by Dr.Jit's LLVM backend was found (found: {seen}). {FIX}")


def configure():
    """Set ``DRJIT_LIBLLVM_PATH`` to a usable libLLVM and return that path."""
    path = find_libllvm()
    os.environ[ENV_VAR] = path
    return path


def cpu_vector_width():
    """The widest SIMD extension the CPU reports, e.g. 'AVX-512 (16 floats)'."""
    try:
        with open("/proc/cpuinfo") as f:
            flags = f.read()
    except OSError:
        return platform.machine()
    for flag, label in (("avx512f", "AVX-512 (16 floats)"), ("avx2", "AVX2 (8 floats)"),
                        ("avx", "AVX (8 floats)"), ("sse4_2", "SSE4.2 (4 floats)")):
        if flag in flags:
            return label
    if platform.machine() in ("aarch64", "arm64"):
        return "NEON (4 floats)"
    return platform.machine()

"""Find a shared libLLVM that Dr.Jit 1.5's LLVM backend can use, by trying it.

Dr.Jit loads libLLVM lazily, the first time an ``llvm_*`` variant is used, from
the path in ``DRJIT_LIBLLVM_PATH`` or from its own short list of names.  A
version number says little about whether that works:

* LLVM 14 and older are refused by Dr.Jit 1.5 (it needs opaque pointers);
* LLVM 15 loads, but Dr.Jit 1.5 emits ``llvm.maximum``/``llvm.minimum`` for float
  min/max, which LLVM 15's x86 back end cannot select on *any* x86 CPU: the
  first kernel that uses ``dr.maximum`` aborts the process ("LLVM ERROR: Cannot
  select: ... fmaximum");
* LLVM 16.0.6 (Debian 12's ``libllvm16``) aborts the same way (measured on AMD Zen 3
  with AVX2, 2026-12-24: "Cannot select: f32 = fminimum"; x86's missing lowering of
  these intrinsics is llvm/llvm-project#53353);
* LLVM 19 works (Debian 12 ships ``libllvm19``, the tested choice).

So a library is accepted only after a **probe**: a child process (an abort
cannot take the caller down) loads it into Dr.Jit with a private, empty kernel
cache and compiles and runs one kernel using the operations that brdfkit's
plugins and Mitsuba's need (``dr.maximum``, ``dr.minimum``, ``dr.fma``,
``dr.select``, a gather and a scatter-add, in float and int), and checks the
numbers.  Versions below 15 are skipped without a probe (known bad); no version
is accepted without one.  Verdicts are cached per (path, size, mtime, Dr.Jit
version) in ``$XDG_CACHE_HOME/brdfkit/libllvm.json`` and, for child processes,
in the environment, so that a normal start pays only a ``stat``.

:func:`find_libllvm` honours ``DRJIT_LIBLLVM_PATH`` when it is set (probing it;
a path that is missing or fails is an :class:`~brdfkit.errors.EnvironmentProblem`
naming the fix), otherwise it returns the newest candidate that passes.
:func:`configure` writes the choice into the environment before Dr.Jit's LLVM
backend starts.  ``python -m brdfkit.libllvm`` prints one line per candidate
and exits 1 when none passes (``scripts/setup.sh`` installs ``libllvm19`` then).
"""

import functools
import glob
import json
import os
import platform
import re
import subprocess
import sys
import tempfile

from .errors import EnvironmentProblem

ENV_VAR = "DRJIT_LIBLLVM_PATH"
#: Colon-separated library folders to search instead of :data:`SEARCH_DIRS` (tests, setup).
DIRS_VAR = "BRDFKIT_LIBLLVM_DIRS"
#: Set by :func:`configure` for child processes: the key of the library that passed.
PASSED_VAR = "BRDFKIT_LIBLLVM_PASSED"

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
    f"{ENV_VAR} at one (LLVM 19 is tested; 15 and 16 abort), or use the CPU variant "
    "that needs no LLVM: brdfkit.set_variant('scalar_rgb') / --variant scalar_rgb "
    "(about 40x slower for the Python plugins, fine for debugging)."
)

PROBE_TIMEOUT = 120
#: Part of every cache key: a new probe invalidates old verdicts.
PROBE_VERSION = 2

#: The probe's kernel: every operation below appears in one compiled kernel, and
#: the numbers are checked.  ``SALT`` makes the kernel's IR new to Dr.Jit, so that
#: no cached kernel compiled by another libLLVM can answer for this one.
PROBE_CODE = r"""
import sys
import drjit as dr
from drjit.llvm import Float, Int, UInt32
SALT = float(sys.argv[1])
x = Float(1.0, -2.0, 3.5, -0.25) + SALT
i = Int(3, -7, 12, 0)
src = Float(10.0, 20.0, 30.0, 40.0) + SALT
acc = dr.zeros(Float, 2)
dr.scatter_add(acc, x, UInt32(0, 1, 0, 1))
f = (dr.maximum(x, 0.0) + dr.minimum(x, -1.0) + dr.fma(x, 2.0, 1.0)
     + dr.select(x > 0.0, x, -x) + dr.gather(Float, src, UInt32(3, 2, 1, 0)))
j = dr.maximum(i, 0) + dr.minimum(i, 5) + dr.select(i > 2, i, -i)
dr.eval(f, j, acc)
ref = [max(v, 0.0) + min(v, -1.0) + (2.0 * v + 1.0) + abs(v) + s
       for v, s in zip([1.0 + SALT, -2.0 + SALT, 3.5 + SALT, -0.25 + SALT],
                       [40.0 + SALT, 30.0 + SALT, 20.0 + SALT, 10.0 + SALT])]
ref_j = [max(v, 0) + min(v, 5) + (v if v > 2 else -v) for v in (3, -7, 12, 0)]
ref_acc = [(1.0 + SALT) + (3.5 + SALT), (-2.0 + SALT) + (-0.25 + SALT)]
ok = (all(abs(a - b) < 1e-4 * (1 + abs(b)) for a, b in zip(f.numpy().tolist(), ref))
      and j.numpy().tolist() == ref_j
      and all(abs(a - b) < 1e-4 * (1 + abs(b)) for a, b in zip(acc.numpy().tolist(), ref_acc)))
print("PROBE-OK" if ok else "PROBE-WRONG %r %r %r" % (f, j, acc))
"""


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


def known_bad(version):
    """Why this major version cannot work, known without a probe, or None.

    >>> known_bad(14)
    'LLVM 14 is refused by Dr.Jit 1.5 (it needs LLVM 15 or newer)'
    >>> known_bad(15) is None  # 15 loads; only a probe shows that it aborts
    True
    """
    if version is not None and version < 15:
        return f"LLVM {version} is refused by Dr.Jit 1.5 (it needs LLVM 15 or newer)"
    return None


def candidates(dirs=None):
    """Every libLLVM file found, as (path, major version or None), newest first.

    ``dirs`` defaults to ``$BRDFKIT_LIBLLVM_DIRS`` (colon-separated) when set, else
    :data:`SEARCH_DIRS` and ``/usr/lib/llvm-*/lib``.
    """
    extra_glob = dirs is None and not os.environ.get(DIRS_VAR)
    dirs = search_dirs() if dirs is None else dirs
    found = {}
    for d in dirs:
        for pattern in SEARCH_GLOBS[:2]:
            for p in sorted(glob.glob(os.path.join(d, pattern))):
                found.setdefault(os.path.realpath(p), p)
    if extra_glob:
        for p in sorted(glob.glob(SEARCH_GLOBS[2])):
            found.setdefault(os.path.realpath(p), p)
    out = [(p, llvm_version(p) or llvm_version(real)) for real, p in found.items()]
    return sorted(out, key=lambda pv: (pv[1] or 0, pv[0]), reverse=True)


def search_dirs():
    given = os.environ.get(DIRS_VAR)
    return tuple(d for d in given.split(os.pathsep) if d) if given else SEARCH_DIRS


# --- the probe ------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _drjit_version():
    try:
        import importlib.metadata
        return importlib.metadata.version("drjit")
    except Exception:  # not installed: the probe will say so
        return "unknown"


def _key(path):
    """The identity of a library file for the verdict cache, or None if it is missing."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (f"{os.path.realpath(path)}|{st.st_size}|{int(st.st_mtime)}|drjit {_drjit_version()}"
            f"|probe {PROBE_VERSION}")


def _cache_file():
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "brdfkit", "libllvm.json")


def _read_cache():
    try:
        with open(_cache_file()) as f:
            data = json.load(f)
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _write_cache(key, verdict):
    """Record a verdict; an unwritable cache only costs a probe next time."""
    path = _cache_file()
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        data = _read_cache()
        data[key] = verdict
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".libllvm-")
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, sort_keys=True)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError:
        pass


def _summarise_failure(returncode, out, err):
    """One line saying why a probe failed."""
    lines = [ln.strip() for ln in (err or "").splitlines() if ln.strip()]
    llvm = [ln for ln in lines if ln.startswith("LLVM ERROR")]
    text = llvm[0] if llvm else (lines[-1] if lines else (out or "").strip() or "no output")
    text = re.sub(r"\s+", " ", text)
    text = re.sub(r"0x[0-9a-f]+: ", "", text)           # LLVM's node addresses
    text = re.sub(r"(,? 0x[0-9a-f]+)+", "", text).strip()
    if len(text) > 160:
        text = text[:157] + "..."
    if returncode is not None and returncode < 0:
        import signal
        try:
            sig = signal.Signals(-returncode).name
        except ValueError:
            sig = f"signal {-returncode}"
        return f"the probe kernel killed Dr.Jit ({sig}): {text}"
    return f"the probe failed: {text}"


def run_probe(path, timeout=PROBE_TIMEOUT):
    """Probe one library in a child process; returns ``(ok, reason or None)``.

    Uncached: :func:`probe` is the cached form.
    """
    import random
    env = dict(os.environ)
    env[ENV_VAR] = path
    env.pop(PASSED_VAR, None)
    with tempfile.TemporaryDirectory(prefix="brdfkit-llvm-probe-") as home:
        env["HOME"] = home  # a private, empty Dr.Jit kernel cache (~/.drjit)
        salt = str(random.randint(1, 10 ** 6) / 2 ** 21)
        try:
            r = subprocess.run([sys.executable, "-c", PROBE_CODE, salt], env=env,
                               capture_output=True, text=True, timeout=timeout,
                               stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            return False, f"the probe did not finish in {timeout} s"
    if r.returncode == 0 and "PROBE-OK" in r.stdout:
        return True, None
    if r.returncode == 0:
        return False, f"the probe computed wrong numbers: {r.stdout.strip()[:160]}"
    return False, _summarise_failure(r.returncode, r.stdout, r.stderr)


def probe(path, use_cache=True):
    """Whether Dr.Jit can compile and run kernels with this library: ``(ok, reason)``.

    The verdict is cached per (path, size, mtime, Dr.Jit version).
    """
    key = _key(path)
    if key is None:
        return False, "file not found"
    if use_cache:
        if os.environ.get(PASSED_VAR) == key:
            return True, None
        cached = _read_cache().get(key)
        if isinstance(cached, dict) and "ok" in cached:
            return bool(cached["ok"]), cached.get("reason")
    ok, reason = run_probe(path)
    _write_cache(key, {"ok": ok, "reason": reason})
    return ok, reason


def verdicts(dirs=None, prober=None, stop_at_first=False):
    """Every candidate with its verdict, newest first: dicts of path, version, ok, reason.

    Known-bad versions are not probed (``probed`` False).  With ``stop_at_first`` the
    list ends at the first library that passes.
    """
    prober = probe if prober is None else prober
    out = []
    for path, version in candidates(dirs):
        bad = known_bad(version)
        if bad:
            out.append({"path": path, "version": version, "ok": False, "reason": bad,
                        "probed": False})
            continue
        ok, reason = prober(path)
        out.append({"path": path, "version": version, "ok": ok, "reason": reason,
                    "probed": True})
        if ok and stop_at_first:
            break
    return out


def find_libllvm(env=None, dirs=None, prober=None):
    """Path of a libLLVM Dr.Jit 1.5 can use: the newest one that passes the probe.

    ``prober(path) -> (ok, reason)`` defaults to :func:`probe`; tests pass a stub.
    Raises :class:`~brdfkit.errors.EnvironmentProblem` naming the fix when none
    passes, or when ``DRJIT_LIBLLVM_PATH`` points at a missing file or one that
    fails.
    """
    env = os.environ if env is None else env
    prober = probe if prober is None else prober
    given = env.get(ENV_VAR)
    if given:
        if not os.path.exists(given):
            raise EnvironmentProblem(f"{ENV_VAR}={given!r} does not exist. {FIX}")
        reason = known_bad(llvm_version(given) or llvm_version(os.path.realpath(given)))
        if reason is None:
            ok, reason = prober(given)
            if ok:
                return given
        raise EnvironmentProblem(f"{ENV_VAR}={given!r}: {reason}. {FIX}")
    found = verdicts(dirs, prober, stop_at_first=True)
    for v in found:
        if v["ok"]:
            return v["path"]
    seen = "; ".join(f"{v['path']} ({v['reason']})" for v in found) or \
        f"none in {', '.join(search_dirs() if dirs is None else dirs)}"
    raise EnvironmentProblem(
        f"No libLLVM usable by Dr.Jit's LLVM backend was found (found: {seen}). {FIX}")


def configure():
    """Set ``DRJIT_LIBLLVM_PATH`` to a usable libLLVM and return that path.

    Child processes inherit the choice and its passed probe (no second probe).
    """
    path = find_libllvm()
    os.environ[ENV_VAR] = path
    key = _key(path)
    if key:
        os.environ[PASSED_VAR] = key
    return path


def cpu_name():
    """The CPU's model name (Linux: /proc/cpuinfo), else what ``platform`` says."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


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


def main(argv=None):
    """``python -m brdfkit.libllvm``: one line per candidate; exit 0 when one passes.

    Used by ``scripts/setup.sh`` to decide whether to install ``libllvm19``.
    ``--all`` probes every candidate (otherwise the search stops at the first pass),
    ``--fresh`` ignores cached verdicts.
    """
    argv = sys.argv[1:] if argv is None else argv
    fresh = "--fresh" in argv
    prober = (lambda p: probe(p, use_cache=False)) if fresh else probe
    given = os.environ.get(ENV_VAR)
    if given:
        try:
            find_libllvm(prober=prober)
            print(f"libLLVM: {given} ({ENV_VAR}) passes the probe")
            return 0
        except EnvironmentProblem as exc:
            print(f"libLLVM: rejected {exc}")
            return 1
    found = verdicts(prober=prober, stop_at_first="--all" not in argv)
    chosen = next((v for v in found if v["ok"]), None)
    for v in found:
        if not v["ok"]:
            print(f"libLLVM: rejected {v['path']}: {v['reason']}")
    if chosen is None:
        where = ", ".join(search_dirs()) + ("" if os.environ.get(DIRS_VAR) else
                                             " and /usr/lib/llvm-*/lib")
        print(f"libLLVM: none usable ({len(found)} found in {where})")
        return 1
    print(f"libLLVM: using {chosen['path']} (passes the probe)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

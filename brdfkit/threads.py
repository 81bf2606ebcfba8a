"""Dr.Jit's thread pool in brdfkit's worker processes, and the OpenEXR guard it needs.

Dr.Jit runs LLVM kernels on nanothread, whose worker threads spin for up to 20 ms
(``NANOTHREAD_MAX_IDLE_MS``) after each task before they sleep.  brdfkit's jobs
launch many small kernels with Python and numpy work between them, so an idle
worker thread spins through most of that work: two worker processes of a 2-core
machine, each with its own two-thread pool, take one core from each other (the
report's stability sweep ran in 38-52 s that way, in 24-28 s with one thread each:
docs/performance.md).  So a pool of worker processes that fills the machine gives
each worker ``cores // workers`` threads (:func:`per_worker`, :func:`limit`).

Mitsuba 3.9.1 deadlocks reading or writing an OpenEXR file when Dr.Jit has one
thread: its ``EXRThreadPool`` hands OpenEXR's tasks to nanothread with
``do_async`` and waits for them in place only when ``pool_size() == 0``, but
nanothread counts the calling thread, so a pool without worker threads reports 1
and the tasks never run (``src/core/bitmap.cpp``; nanothread's ``pool_set_size``).
Every place brdfkit reads or writes an EXR, or loads something that may hold one
(a material's bitmap texture, a scene's environment map), does so inside
:func:`exr_safe`, which gives the pool one worker thread for that time.

nanothread's worker threads compute with denormals flushed (SSE's FTZ and DAZ bits
set); the thread that calls Dr.Jit does not, and it runs a launch itself when the
pool has no worker thread (one thread: every launch) or the launch is a single
block (two threads: a launch of a few packets).  So a kernel's result could depend on
the thread count: on an AVX2 machine with one thread, Mitsuba's ``roughdielectric``
(Beckmann, alpha 0.5) returned NaN from ``eval`` at 3 of the energy check's 7800 lobe
search directions, and ``blendbsdf`` of ``diffuse`` and ``roughconductor`` at 2,
where with two threads, or with the caller flushing too, it returned none (measured
2026-12-23).  brdfkit's entry points that launch kernels (the checks, renders,
studies, report jobs, the command) run inside :func:`denormals_flushed`, which sets
the calling thread's FTZ and DAZ bits as nanothread's workers have them, and restores
them after: every launch then computes in the mode Mitsuba's renders use.
"""

import contextlib
import ctypes
import functools
import os
import platform
import threading


#: When set (an integer >= 1), the cores brdfkit's processes may use.  A harness that runs
#: several of them at once (pytest-xdist's workers, a batch queue's jobs) gives each its
#: share; the processes they start (a report, its workers, a command) inherit it.  Unset:
#: every CPU the process may run on.
CORES_VAR = "BRDFKIT_CORES"


def cores():
    """The CPU cores this process may use: those it may run on, at most
    ``$BRDFKIT_CORES`` (:data:`CORES_VAR`) where that is set."""
    try:
        n = len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    share = os.environ.get(CORES_VAR, "").strip()
    if not share:
        return n
    value = int(share) if share.isdigit() else 0
    if value < 1:
        from .errors import ParameterError
        raise ParameterError(CORES_VAR, share, "an integer >= 1 (or unset: every core)")
    return min(n, value)


def per_worker(workers):
    """Dr.Jit threads for each of ``workers`` processes that share this machine.

    >>> per_worker(1) == cores()
    True
    >>> per_worker(10 * cores())
    1
    """
    return max(1, cores() // max(1, int(workers)))


def limit(threads):
    """Give this process's Dr.Jit ``threads`` threads (the caller's included)."""
    import drjit as dr
    dr.set_thread_count(max(1, int(threads)))


_LOCK = threading.Lock()
_HELD = [0, None]          # how many exr_safe() blocks are open, the count before the first


@contextlib.contextmanager
def exr_safe():
    """Inside: at least one nanothread worker thread, so that Mitsuba's OpenEXR reads
    and writes can run (see the module docstring); the count is restored when the
    last open block (of any thread) ends.

    >>> import drjit as dr
    >>> before = dr.thread_count()
    >>> with exr_safe():
    ...     dr.thread_count() >= 2
    True
    >>> dr.thread_count() == before
    True
    """
    import drjit as dr
    with _LOCK:
        if _HELD[0] == 0:
            _HELD[1] = dr.thread_count()
            if _HELD[1] < 2:
                dr.set_thread_count(2)
        _HELD[0] += 1
    try:
        yield
    finally:
        with _LOCK:
            _HELD[0] -= 1
            if _HELD[0] == 0 and _HELD[1] < 2:
                dr.set_thread_count(_HELD[1])


def cap():
    """At most :func:`cores` Dr.Jit threads in this process (nanothread starts one per
    hardware thread; a process given fewer, by :func:`limit` or ``$BRDFKIT_CORES``,
    keeps its count).  A thread beyond the process's share spins against the other
    processes' work: a `brdfkit check` of two materials used 2.6-2.8 s of CPU with
    two threads against 2.0-2.2 s with one, and a report of the fault tests (one
    worker) 7.0-7.2 s against 6.2 s (measured on 2 cores)."""
    import drjit as dr
    n = cores()
    with _LOCK:
        if not _HELD[0] and dr.thread_count() > n:   # never inside an exr_safe block
            dr.set_thread_count(n)


#: SSE's MXCSR bits flush-to-zero (15) and denormals-are-zero (6).
FTZ_DAZ = 0x8040
#: Where glibc and musl keep MXCSR in x86-64's ``fenv_t`` (32 bytes), read and written
#: by ``fegetenv``/``fesetenv``: no compiler or extension is needed to set it.
_FENV_SIZE, _MXCSR_OFFSET = 32, 28
_FLUSH = threading.local()          # per thread (MXCSR is): open blocks, saved environment


def _libc():
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return None
    try:
        libc = ctypes.CDLL(None)
        return libc if hasattr(libc, "fegetenv") and hasattr(libc, "fesetenv") else None
    except OSError:
        return None


_LIBC = _libc()


def mxcsr():
    """The calling thread's MXCSR, or None where it cannot be read (not x86-64 Linux)."""
    if _LIBC is None:
        return None
    env = (ctypes.c_uint8 * _FENV_SIZE)()
    return _mxcsr_of(env) if _LIBC.fegetenv(env) == 0 else None


def _mxcsr_of(env):
    return int.from_bytes(bytes(env[_MXCSR_OFFSET:_MXCSR_OFFSET + 4]), "little")


def _set_mxcsr_bits(env, bits):
    value = _mxcsr_of(env) | bits
    flushed = (ctypes.c_uint8 * _FENV_SIZE).from_buffer_copy(bytes(env))
    flushed[_MXCSR_OFFSET:_MXCSR_OFFSET + 4] = list(value.to_bytes(4, "little"))
    return flushed


@contextlib.contextmanager
def denormals_flushed():
    """Inside: the calling thread flushes denormals (FTZ and DAZ), as nanothread's
    worker threads do, so that a Dr.Jit launch computes alike whichever thread runs it
    (see the module docstring); the thread's floating-point environment is restored
    when its outermost block ends.  A no-op where MXCSR cannot be set (not x86-64
    Linux): there the caller's mode stays.

    >>> import numpy as np
    >>> tiny = np.float32(1e-39)                     # a float32 denormal
    >>> with denormals_flushed():
    ...     flushed = float(tiny * np.float32(1))
    >>> flushed == 0.0 or mxcsr() is None
    True
    >>> float(tiny * np.float32(1)) > 0              # restored after
    True
    """
    depth = getattr(_FLUSH, "depth", 0)
    if depth == 0 and _LIBC is not None:
        saved = (ctypes.c_uint8 * _FENV_SIZE)()
        if _LIBC.fegetenv(saved) == 0 and _LIBC.fesetenv(_set_mxcsr_bits(saved, FTZ_DAZ)) == 0:
            _FLUSH.saved = saved
        else:
            _FLUSH.saved = None
    _FLUSH.depth = depth + 1
    try:
        yield
    finally:
        _FLUSH.depth -= 1
        if _FLUSH.depth == 0 and getattr(_FLUSH, "saved", None) is not None:
            _LIBC.fesetenv(_FLUSH.saved)
            _FLUSH.saved = None


def flushing_denormals(func):
    """``func`` run inside :func:`denormals_flushed` (a decorator)."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with denormals_flushed():
            return func(*args, **kwargs)
    return wrapper

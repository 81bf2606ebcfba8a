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
"""

import contextlib
import os
import threading


def cores():
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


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

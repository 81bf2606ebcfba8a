"""A process pool that survives its jobs: a crashed or hung job fails alone.

:class:`ProcessPool` runs one job at a time in each of its spawned worker
processes.  A worker that dies while it runs a job (a plugin's ``os.abort()``, a
segfault, ``os._exit``) fails that job alone with :class:`JobCrashed`, naming the
signal, and is replaced by a fresh process for the rest; a job that runs past
``job_timeout`` seconds has its worker killed and fails with :class:`JobTimedOut`.
The standard library's ``ProcessPoolExecutor`` can do neither: a dead worker breaks
the whole pool (every pending job fails, unnamed), and a running job cannot be
stopped.  Used by the report's local executor and by ``check`` for materials of
imported plugin files.

Workers never outlive their parent (:func:`die_with_parent`).
"""

import concurrent.futures as cf
import multiprocessing
import os
import signal
import sys
import threading
import time

#: Seconds between the watchdog's looks at the parent pid.
WATCHDOG_PERIOD = 0.5


def die_with_parent(parent_pid):
    """Make this process exit when ``parent_pid`` (its parent) dies."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(WATCHDOG_PERIOD)

    if os.getppid() != parent_pid:          # it died before we could ask
        os._exit(1)
    threading.Thread(target=watch, name="brdfkit-parent-watchdog", daemon=True).start()


def default_workers():
    """The pools' default size: two processes, or one on a single core."""
    return min(2, os.cpu_count() or 1)


def init_worker(variant, plugins=(), parent_pid=None, threads=None):
    """A worker's start: die with ``parent_pid``, ignore Ctrl-C (it goes to the whole
    process group: the parent handles it and ends the workers; a worker must not die of
    it half-way through writing a job), give Dr.Jit ``threads`` threads (None: its
    default; see :mod:`brdfkit.threads`), set ``variant`` and run the user's plugin
    records.  A failure there is left to each job, which runs the same setup again
    (:func:`brdfkit.plugins.ensure_variant`) and reports it as its own error."""
    if parent_pid is not None:
        die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from .plugins import ensure_variant
    if threads is not None:
        from .threads import limit
        limit(threads)
    try:
        ensure_variant(variant, plugins)
    except Exception:
        pass


class JobCrashed(RuntimeError):
    """The worker process running a job died (a signal, os._exit, a native abort)."""


class JobTimedOut(RuntimeError):
    """A job ran past the job timeout; its worker was killed."""


def _signal_text(exitcode):
    if exitcode is not None and exitcode < 0:
        try:
            return f"was killed by signal {signal.Signals(-exitcode).name} ({-exitcode})"
        except ValueError:
            return f"was killed by signal {-exitcode}"
    return f"exited with status {exitcode}"


def _worker_main(conn, initializer, initargs):
    initializer(*initargs)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        fn, args = task
        conn.send(("started", None))          # the job's clock starts now, not at spawn
        try:
            reply = ("ok", fn(*args))
        except BaseException as exc:          # reported as the job's error, not lost
            reply = ("error", exc)
        try:
            conn.send(reply)
        except Exception as exc:              # an unpicklable result or error
            conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))


class _Worker:
    def __init__(self, ctx, initializer, initargs):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, initializer, initargs),
                                daemon=True)
        self.proc.start()
        child.close()
        self.task = None                 # (future, started or None) while it has one

    def kill(self):
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()


class ProcessPool:
    """A pool of ``workers`` processes (spawned: Dr.Jit must not be forked), one job
    at a time each, each started with ``initializer(*initargs)``.

    A worker that dies while it runs a job (a plugin's ``os.abort()``, a segfault,
    ``os._exit``) fails that job alone, its error naming the signal, and is replaced
    by a fresh process for the rest; a job that runs past ``job_timeout`` seconds has
    its worker killed and fails alone, saying so (:class:`JobCrashed`,
    :class:`JobTimedOut`).  The standard library's process pool cannot do either: a
    dead worker breaks the whole pool, and a running job cannot be stopped."""

    def __init__(self, initializer, initargs=(), workers=None, job_timeout=None):
        self.workers = workers or default_workers()
        self.job_timeout = job_timeout
        self._ctx = multiprocessing.get_context("spawn")
        self._init = (initializer, tuple(initargs))
        self._pool = [self._start() for _ in range(self.workers)]
        self._queue = []                 # (future, fn, args) not yet sent

    def _start(self):
        return _Worker(self._ctx, *self._init)

    def submit(self, fn, *args):
        fut = cf.Future()
        self._queue.append((fut, fn, args))
        self._dispatch()
        return fut

    def _dispatch(self):
        for i, w in enumerate(self._pool):
            while w.task is None and self._queue:
                fut, fn, args = self._queue.pop(0)
                if not fut.set_running_or_notify_cancel():
                    continue
                try:
                    w.conn.send((fn, args))
                except (OSError, ValueError):      # the worker is gone: a new one
                    w.kill()
                    w = self._pool[i] = self._start()
                    w.conn.send((fn, args))
                w.task = (fut, None)

    def _replace(self, i, error):
        w = self._pool[i]
        fut = w.task[0] if w.task else None
        w.kill()
        self._pool[i] = self._start()
        if fut is not None and not fut.done():
            fut.set_exception(error)

    def _crashed(self, i):
        """Worker ``i`` died: its job fails naming how, and a fresh worker takes over."""
        w = self._pool[i]
        w.proc.join(5)
        self._replace(i, JobCrashed(f"the worker process running this job "
                                    f"{_signal_text(w.proc.exitcode)}"))

    def _poll(self, timeout):
        from multiprocessing.connection import wait
        busy = [(i, w) for i, w in enumerate(self._pool) if w.task is not None]
        if not busy:
            return
        now = time.monotonic()
        started = [w.task[1] for _, w in busy if w.task[1] is not None]
        if self.job_timeout and started:
            deadline = min(started) + self.job_timeout
            timeout = max(0.0, min(timeout, deadline - now))
        ready = wait([w.conn for _, w in busy] + [w.proc.sentinel for _, w in busy], timeout)
        for i, w in busy:
            if w.conn in ready:
                try:
                    status, value = w.conn.recv()
                except (EOFError, OSError):
                    self._crashed(i)
                    continue
                if status == "started":
                    w.task = (w.task[0], time.monotonic())
                    continue
                fut, w.task = w.task[0], None
                if status == "ok":
                    fut.set_result(value)
                else:
                    fut.set_exception(value)
            elif w.proc.sentinel in ready:
                self._crashed(i)
            elif self.job_timeout and w.task[1] is not None and \
                    time.monotonic() - w.task[1] >= self.job_timeout:
                self._replace(i, JobTimedOut(f"ran past the job timeout of "
                                             f"{self.job_timeout:g} s (--job-timeout); "
                                             f"its worker was killed"))
        self._dispatch()

    def result(self, fut):
        return fut.result()

    def wait_first(self, futures):
        while not any(f.done() for f in futures):
            self._poll(1.0)
        done = {f for f in futures if f.done()}
        return done, set(futures) - done

    def close(self, cancel=False):
        """Shut down; ``cancel`` drops queued jobs and ends running ones at once, so that
        no job writes after the (partial) report is written."""
        for fut, _, _ in self._queue:
            fut.cancel()
        self._queue = []
        for w in self._pool:
            if cancel or w.task is not None:
                w.kill()
                continue
            try:
                w.conn.send(None)
            except (OSError, ValueError):
                pass
        for w in self._pool:
            w.proc.join(10)
            if w.proc.is_alive():
                w.kill()

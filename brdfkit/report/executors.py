"""Where report jobs run: a local process pool (default) or Dask.

Both expose ``submit(fn, *args) -> job``, ``wait_first(jobs) -> (done, pending)``,
``result(job)`` (raising :class:`~brdfkit.pool.JobCrashed` or
:class:`~brdfkit.pool.JobTimedOut` for a job that crashed or ran too long) and
``close(cancel)``.  Workers set the Mitsuba variant once (the local
pool's initializer; on Dask the first job on a worker does it, later ones find
it set), then run the user's plugin files the same way: every job carries them
(:func:`brdfkit.report.jobs.run_job` runs those not yet run in its process).

Workers never outlive their run.  A local worker asks the kernel for SIGKILL when
its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``) and also runs a watchdog
thread that exits the process once its parent pid changes (every platform); the
multiprocessing resource tracker exits when the last process holding its pipe
has gone.  Dask's LocalCluster workers exit when the process holding their nanny
does (Dask's own parent-alive pipe).
"""

import os
import time

from ..errors import EnvironmentProblem, ParameterError
from ..pool import JobCrashed, JobTimedOut, ProcessPool, default_workers, init_worker
from ..threads import per_worker

class LocalExecutor(ProcessPool):
    """The report's local pool (:class:`brdfkit.pool.ProcessPool`): each worker sets
    the variant and runs the user's plugin files at start, and its Dr.Jit has its
    share of the cores (:func:`brdfkit.threads.per_worker`: two workers on two cores
    run one thread each, which nanothread's spinning threads would otherwise slow)."""

    name = "local"

    def __init__(self, variant, workers=None, plugins=(), job_timeout=None):
        workers = workers or default_workers()
        super().__init__(init_worker, (variant, list(plugins), os.getpid(),
                                       per_worker(workers)), workers, job_timeout)


def check_scheduler_address(address):
    """Raise ParameterError unless ``address`` looks like a Dask scheduler address
    (``tcp://host:port``, ``tls://...``, ``ws://``, ``wss://``, ``inproc://``, ``ucx://``)."""
    if not isinstance(address, str) or "://" not in address:
        raise ParameterError("--scheduler", address,
                             "a Dask scheduler address such as tcp://host:8786")
    scheme, _, loc = address.partition("://")
    schemes = ("tcp", "tls", "ws", "wss", "inproc", "ucx")
    if scheme not in schemes:
        raise ParameterError("--scheduler", address,
                             f"an address whose protocol is one of {', '.join(schemes)} "
                             f"(not {scheme!r})")
    if scheme in ("tcp", "tls", "ws", "wss"):
        host, sep, port = loc.rstrip("/").rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ParameterError("--scheduler", address,
                                 f"{scheme}://HOST:PORT with a port in 1..65535")
    return address


class _DaskJob:
    """A submitted job: its current Dask future, and what to run again."""

    def __init__(self, fut, fn, args):
        self.fut, self.fn, self.args, self.tries = fut, fn, args, 0


class DaskExecutor:
    """dask.distributed: ``scheduler`` (tcp://...) for an existing cluster, or a
    LocalCluster of ``workers`` processes (``processes=False`` keeps it in-process)."""

    name = "dask"

    def __init__(self, variant, workers=None, scheduler=None, processes=True, job_timeout=None):
        self.job_timeout = job_timeout
        self.started = {}                # key -> when the scheduler first had it running
        self.timed_out = {}              # future -> JobTimedOut
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise EnvironmentProblem("--executor dask needs dask.distributed: "
                                     "pip install 'dask[distributed]'") from None
        self.cluster = None
        self.futures = set()
        if scheduler:
            check_scheduler_address(scheduler)
            try:
                self.client = Client(scheduler, timeout="10s")
            except Exception as exc:      # OSError, TimeoutError, ValueError, ...
                raise ParameterError("--scheduler", scheduler,
                                     f"the address of a running Dask scheduler "
                                     f"({type(exc).__name__}: {exc})") from None
        else:
            import dask
            # A job whose worker dies fails at once (allowed failures 0) instead of
            # killing three more workers; brdfkit runs it once more itself
            # (:meth:`_retry_crashed`), so that a job that was only on the same worker
            # as a crash completes and a crashing job fails alone, as on the local
            # pool.  Saturation 1: no job waits assigned to a busy worker.
            with dask.config.set({"distributed.scheduler.worker-saturation": 1.0,
                                  "distributed.scheduler.allowed-failures": 0}):
                self.cluster = LocalCluster(n_workers=workers or default_workers(),
                                            threads_per_worker=1, processes=processes,
                                            dashboard_address=None)
            self.client = Client(self.cluster)
        self.workers = len(self.client.scheduler_info().get("workers", {})) or workers

    def submit(self, fn, *args):
        job = _DaskJob(self.client.submit(fn, *args, pure=False), fn, args)
        self.futures.add(job.fut)
        return job

    def _retry_crashed(self, job):
        """A job whose worker died is run once more (a job that was only beside the
        crash then completes); one whose worker dies again crashed itself."""
        if job.tries or job.fut.status != "error" or \
                type(job.fut.exception()).__name__ != "KilledWorker":
            return False
        self.futures.discard(job.fut)
        job.tries += 1
        job.fut = self.client.submit(job.fn, *job.args, pure=False)
        self.futures.add(job.fut)
        return True

    def wait_first(self, jobs):
        """The first finished jobs.  With a job timeout, a job running (on the
        scheduler's word) past it is cancelled and its worker process ended (its
        nanny starts a new one): the job fails alone, :class:`JobTimedOut`."""
        from distributed import TimeoutError as DaskTimeout
        from distributed import wait
        jobs = set(jobs)
        while True:
            expired = {j for j in jobs if j in self.timed_out}
            if expired:
                for j in expired:
                    self.futures.discard(j.fut)
                return expired, jobs - expired
            by_fut = {j.fut: j for j in jobs}
            try:
                res = wait(list(by_fut), return_when="FIRST_COMPLETED",
                           timeout=1.0 if self.job_timeout else None)
            except (DaskTimeout, TimeoutError):
                self._expire(jobs)
                continue
            done = {by_fut[f] for f in res.done}
            done = {j for j in done if not self._retry_crashed(j)}
            if done:
                for j in done:
                    self.futures.discard(j.fut)
                return done, jobs - done

    def _expire(self, jobs):
        now = time.monotonic()
        by_key = {j.fut.key: j for j in jobs}
        for worker, keys in self.client.processing().items():
            for key in keys:
                start = self.started.setdefault(key, now)
                job = by_key.get(key)
                if job is not None and now - start >= self.job_timeout:
                    self.timed_out[job] = JobTimedOut(
                        f"ran past the job timeout of {self.job_timeout:g} s "
                        f"(--job-timeout); its Dask worker was restarted")
                    job.fut.cancel()
                    try:
                        self.client.restart_workers([worker])
                    except Exception:
                        pass

    def result(self, job):
        if job in self.timed_out:
            raise self.timed_out.pop(job)
        try:
            return job.fut.result()
        except Exception as exc:
            if type(exc).__name__ == "KilledWorker":
                raise JobCrashed("the Dask worker process running this job died, twice (a "
                                 "crash: its worker's log says the signal)") from None
            raise

    def close(self, cancel=False):
        """Shut down the client (and the LocalCluster); ``cancel`` first cancels every
        job not finished.  A second Ctrl-C while this runs is ignored here: the caller
        still writes the report of what finished."""
        try:
            if cancel and self.futures:
                try:
                    self.client.cancel(list(self.futures), force=True)
                except Exception:
                    pass
            try:
                self.client.close(timeout=10)
            except Exception:
                pass
            if self.cluster is not None:
                try:
                    self.cluster.close(timeout=10)
                except Exception:
                    pass
        except KeyboardInterrupt:
            pass


EXECUTORS = {"local": LocalExecutor, "dask": DaskExecutor}


def check_executor(name, scheduler=None, workers=None):
    """The executor arguments' checks, made before any work (ParameterError)."""
    if name not in EXECUTORS:
        raise ParameterError("--executor", name, "one of " + ", ".join(EXECUTORS))
    if scheduler and name != "dask":
        raise ParameterError("--scheduler", scheduler, "used with --executor dask only")
    if scheduler:
        check_scheduler_address(scheduler)
    if workers is not None and workers < 1:
        raise ParameterError("--workers", workers, "an integer >= 1")


def make_executor(name, variant, workers=None, scheduler=None, plugins=(), job_timeout=None,
                  **kwargs):
    """An executor; ``plugins`` (plugin records) are run by each local worker at start
    (Dask workers run them with their first job)."""
    check_executor(name, scheduler, workers)
    if name == "dask":
        return DaskExecutor(variant, workers, scheduler, job_timeout=job_timeout, **kwargs)
    return LocalExecutor(variant, workers, plugins, job_timeout=job_timeout)

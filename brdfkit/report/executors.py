"""Where report jobs run: a local process pool (default) or Dask.

Both expose ``submit(fn, *args) -> future``, ``wait_first(futures) -> (done,
pending)`` and ``close(cancel)``.  Workers set the Mitsuba variant once (the local
pool's initializer; on Dask the first job on a worker does it, later ones find
it set).
"""

import concurrent.futures as cf
import multiprocessing
import os

from ..errors import EnvironmentProblem, ParameterError


def _init_worker(variant):
    from .jobs import ensure_variant
    ensure_variant(variant)


class LocalExecutor:
    """A process pool of ``workers`` processes (spawned: Dr.Jit must not be forked)."""

    name = "local"

    def __init__(self, variant, workers=None):
        workers = workers or min(2, os.cpu_count() or 1)
        self.pool = cf.ProcessPoolExecutor(max_workers=workers,
                                           mp_context=multiprocessing.get_context("spawn"),
                                           initializer=_init_worker, initargs=(variant,))
        self.workers = workers

    def submit(self, fn, *args):
        return self.pool.submit(fn, *args)

    def wait_first(self, futures):
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED)

    def close(self, cancel=False):
        """Shut down; ``cancel`` drops queued jobs and ends running ones at once, so that
        no job writes after the (partial) report is written."""
        if cancel:
            for proc in list(getattr(self.pool, "_processes", {}).values()):
                proc.terminate()
        self.pool.shutdown(wait=True, cancel_futures=cancel)


class DaskExecutor:
    """dask.distributed: ``scheduler`` (tcp://...) for an existing cluster, or a
    LocalCluster of ``workers`` processes (``processes=False`` keeps it in-process)."""

    name = "dask"

    def __init__(self, variant, workers=None, scheduler=None, processes=True):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise EnvironmentProblem("--executor dask needs dask.distributed: "
                                     "pip install 'dask[distributed]'") from None
        self.cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout="10s")
            except OSError as exc:
                raise ParameterError("--scheduler", scheduler,
                                     f"the address of a running Dask scheduler ({exc})") from None
        else:
            self.cluster = LocalCluster(n_workers=workers or min(2, os.cpu_count() or 1),
                                        threads_per_worker=1, processes=processes,
                                        dashboard_address=None)
            self.client = Client(self.cluster)
        self.workers = len(self.client.scheduler_info().get("workers", {})) or workers

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait_first(self, futures):
        from distributed import wait
        res = wait(list(futures), return_when="FIRST_COMPLETED")
        return set(res.done), set(res.not_done)

    def close(self, cancel=False):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


EXECUTORS = {"local": LocalExecutor, "dask": DaskExecutor}


def make_executor(name, variant, workers=None, scheduler=None, **kwargs):
    if name not in EXECUTORS:
        raise ParameterError("--executor", name, "one of " + ", ".join(EXECUTORS))
    if scheduler and name != "dask":
        raise ParameterError("--scheduler", scheduler, "used with --executor dask only")
    if workers is not None and workers < 1:
        raise ParameterError("--workers", workers, "an integer >= 1")
    if name == "dask":
        return DaskExecutor(variant, workers, scheduler, **kwargs)
    return LocalExecutor(variant, workers)

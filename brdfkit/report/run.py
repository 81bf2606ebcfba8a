"""Running a report: plan the jobs, run what is missing, write results and HTML.

One run per report folder: :func:`run_report` holds the folder's lock
(:mod:`.lock`) from before it deletes anything until the page is written; a
second run into the same folder fails at once (:class:`~brdfkit.errors.FolderBusy`)
or, with ``wait``, waits for the first.  Ctrl-C, even a second one while the
executor shuts down, still writes ``results.json`` and ``index.html`` from what
finished.  After a complete run, job folders the spec no longer references are
removed.
"""

import contextlib
import os
import re
import shutil
import signal
import sys
import threading
import time

from ..io import MANIFEST, check_output_dir, warn
from .jobs import load_cached, plan, run_job
from ..plugins import ensure_variant
from ..pool import JobCrashed, JobTimedOut
from .executors import check_executor, make_executor
from .folder import check_folder, remove_job_folder, write_mark, written_figures
from .lock import FolderLock
from .results import write_results


def default_out(spec):
    return os.path.join("reports", spec["name"])


def _progress(total, initial, enabled):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="job", file=sys.stderr, dynamic_ncols=True,
                desc="brdfkit report")


def _failed(job, error, traceback=""):
    return {"hash": job["hash"], "kind": job["kind"], "label": job["label"],
            "status": "failed", "seconds": 0.0, "error": error, "traceback": traceback}


#: Submission order by kind (stable within a kind): the long study jobs first, then the
#: references the renders wait for, so that the pool is not left with one long job at
#: the end (longest-processing-time-first scheduling, by kind).
SUBMIT_ORDER = ("part", "study", "reference", "fit", "check", "profile", "render", "pair")


def execute(job_list, out, executor, progress=True, interrupt_after=None, warn_=warn):
    """Run the jobs not cached in ``out``; returns ``{hash: result}`` and stats.

    A job whose dependency failed fails without running.  On KeyboardInterrupt it
    raises :class:`Interrupted`, which carries the results so far (the caller
    shuts the executor down and writes them).
    """
    results, stats = {}, {"total": len(job_list), "cached": 0, "computed": 0, "failed": 0}
    waiting, running, bar = [], {}, None
    try:
        for job in job_list:
            cached = load_cached(out, job, warn_)
            if cached is not None:
                results[job["hash"]] = cached
                stats["cached"] += 1
            else:
                waiting.append(job)
        bar = _progress(len(job_list), stats["cached"], progress)
        waiting.sort(key=lambda j: SUBMIT_ORDER.index(j["kind"])
                     if j["kind"] in SUBMIT_ORDER else len(SUBMIT_ORDER))
        while waiting or running:
            still = []
            for job in waiting:
                dep_results = [results.get(d) for d in job["deps"]]
                if any(r is not None and r["status"] != "ok" for r in dep_results):
                    results[job["hash"]] = _failed(job, "a job it depends on failed")
                    stats["failed"] += 1
                    bar and bar.update(1)
                elif all(r is not None for r in dep_results):
                    running[executor.submit(run_job, job, out)] = job
                else:
                    still.append(job)
            waiting = still
            if not running:
                continue
            done, _ = executor.wait_first(set(running))
            for fut in done:
                job = running.pop(fut)
                try:
                    res = executor.result(fut)
                except (JobCrashed, JobTimedOut) as exc:
                    res = _failed(job, str(exc))
                except Exception as exc:          # the worker itself died
                    res = _failed(job, f"worker failed: {type(exc).__name__}: {exc}")
                results[job["hash"]] = res
                stats["failed" if res["status"] != "ok" else "computed"] += 1
                bar and bar.update(1)
                if interrupt_after is not None and stats["computed"] >= interrupt_after:
                    raise KeyboardInterrupt("interrupt_after reached (test hook)")
    except KeyboardInterrupt:
        stats["interrupted"] = True
        raise Interrupted(results, stats) from None
    finally:
        if bar is not None:
            bar.close()
    return results, stats


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a report; carries the results finished so far."""

    def __init__(self, results, stats):
        super().__init__("interrupted")
        self.results, self.stats = results, stats


@contextlib.contextmanager
def deferred_sigint():
    """While inside, Ctrl-C (SIGINT) is recorded instead of raised: yields a list that
    holds one entry per SIGINT received.  Only in the main thread (elsewhere a no-op)."""
    seen = []
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return
    previous = signal.signal(signal.SIGINT, lambda *_: seen.append(time.time()))
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous)


#: The temporary folders a job writes before it renames them into place
#: (``tempfile.mkdtemp(prefix=".tmp-<hash>-")``).
_TEMPORARY = re.compile(r"^\.tmp-[0-9a-f]{16}-[A-Za-z0-9_]+$")


def _remove_temporaries(out):
    """Remove what jobs killed mid-way left (their temporary folders, by their names).
    Only called with the folder's lock held: no live run owns them."""
    jobs_dir = os.path.join(out, "jobs")
    if os.path.isdir(jobs_dir):
        for name in os.listdir(jobs_dir):
            if _TEMPORARY.match(name):
                path = os.path.join(jobs_dir, name)
                if os.path.isdir(path):
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    with contextlib.suppress(OSError):
                        os.unlink(path)


_JOB_FOLDER = re.compile(r"^[0-9a-f]{16}$")


def prune_stale_jobs(out, job_list):
    """Remove the job folders of ``out`` that no job of ``job_list`` names, as far as
    brdfkit wrote them (:func:`.folder.remove_job_folder`: a folder with other files is
    kept, renamed, with a warning); returns how many were removed.  Called after a
    complete run only, with the lock held."""
    keep = {job["hash"] for job in job_list}
    jobs_dir = os.path.join(out, "jobs")
    removed = 0
    if os.path.isdir(jobs_dir):
        for name in sorted(os.listdir(jobs_dir)):
            path = os.path.join(jobs_dir, name)
            if _JOB_FOLDER.match(name) and name not in keep and os.path.isdir(path) \
                    and os.path.isfile(os.path.join(path, MANIFEST)):
                removed += remove_job_folder(path)
    return removed


def run_report(spec, out=None, executor="local", scheduler=None, workers=None, progress=True,
               interrupt_after=None, dask_processes=True, wait=False, force=False,
               job_timeout=None):
    """Run the report for a checked spec (:func:`~brdfkit.report.load_spec`).

    Writes ``out`` (default ``reports/<name>/``): ``results.json``, CSV tables,
    ``index.html`` and figures, and returns the results dict.  Ctrl-C (or
    ``interrupt_after`` finished jobs, for tests) writes a consistent partial
    report, marked ``"partial": true``, and raises KeyboardInterrupt; the next
    run completes it, recomputing only unfinished jobs.

    Checked before any work (ParameterError): the executor arguments, that ``out``
    can be written, and that it is empty or a brdfkit report's unless ``force``
    (:mod:`.folder`: brdfkit removes only files it wrote).  ``job_timeout`` (seconds,
    default the spec's ``job_timeout``): a job running longer is killed and fails
    alone.  Raises :class:`~brdfkit.errors.FolderBusy` when another run
    holds ``out`` (unless ``wait``).
    """
    from .html import write_html
    check_executor(executor, scheduler, workers)
    if job_timeout is not None:
        from .spec import check_job_timeout
        check_job_timeout(job_timeout)
    if executor == "local":
        # The workers run here: a variant that cannot start here (no GPU for cuda_*, no
        # libLLVM) is an EnvironmentProblem now, not a failure of every job.
        ensure_variant(spec["variant"])
    out = check_output_dir(out or default_out(spec))
    check_folder(out, force)
    with FolderLock(out, wait=wait):
        write_mark(out, written_figures(out))        # the folder is a report from now on
        _remove_temporaries(out)
        t0 = time.perf_counter()
        job_list = plan(spec)
        kwargs = {"processes": dask_processes} if executor == "dask" else {}
        timeout = job_timeout if job_timeout is not None else spec.get("job_timeout")
        ex = make_executor(executor, spec["variant"], workers, scheduler,
                           plugins=spec.get("plugins", ()), job_timeout=timeout, **kwargs)
        interrupted = False
        try:
            try:
                results, stats = execute(job_list, out, ex, progress, interrupt_after)
            except Interrupted as exc:
                results, stats, interrupted = exc.results, exc.stats, True
        finally:
            # Shutting down, then writing what finished: a Ctrl-C now is recorded, not
            # raised, so that it cannot lose the report (it is raised after).
            with deferred_sigint() as late:
                ex.close(cancel=interrupted)
        with deferred_sigint() as late_too:
            stats["executor"] = ex.name
            _remove_temporaries(out)
            interrupted = interrupted or bool(late)
            complete = all(job["hash"] in results for job in job_list)
            if complete and not interrupted:
                stats["pruned"] = prune_stale_jobs(out, job_list)
            doc = write_results(spec, job_list, results, stats, out, time.perf_counter() - t0,
                                partial=not complete)
            write_html(out)
        interrupted = interrupted or bool(late_too)
    if interrupted:
        what = "partial report" if not complete else "report (complete)"
        raise KeyboardInterrupt(f"report interrupted; {what} in {out}")
    return doc

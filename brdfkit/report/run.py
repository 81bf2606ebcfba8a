"""Running a report: plan the jobs, run what is missing, write results and HTML."""

import os
import sys
import time

from . import jobs as _jobs
from .executors import make_executor
from .results import write_results


def default_out(spec):
    return os.path.join("reports", spec["name"])


def _progress(total, initial, enabled):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="job", file=sys.stderr, dynamic_ncols=True,
                desc="brdfkit report")


def execute(job_list, out, executor, progress=True, interrupt_after=None):
    """Run the jobs not cached in ``out``; returns ``{hash: result}`` and stats.

    A job whose dependency failed fails without running.  On KeyboardInterrupt the
    pending jobs are cancelled and the interrupt is re-raised after the results so
    far are returned through ``partial`` (the caller writes them).
    """
    results, stats = {}, {"total": len(job_list), "cached": 0, "computed": 0, "failed": 0}
    waiting = []
    for job in job_list:
        cached = _jobs.load_cached(out, job)
        if cached is not None:
            results[job["hash"]] = cached
            stats["cached"] += 1
        else:
            waiting.append(job)
    bar = _progress(len(job_list), stats["cached"], progress)
    running = {}
    try:
        while waiting or running:
            still = []
            for job in waiting:
                dep_results = [results.get(d) for d in job["deps"]]
                if any(r is not None and r["status"] != "ok" for r in dep_results):
                    results[job["hash"]] = {**{k: job[k] for k in ("hash", "kind", "label")},
                                            "status": "failed", "seconds": 0.0,
                                            "error": "a job it depends on failed",
                                            "traceback": ""}
                    stats["failed"] += 1
                    bar and bar.update(1)
                elif all(r is not None for r in dep_results):
                    running[executor.submit(_jobs.run_job, job, out)] = job
                else:
                    still.append(job)
            waiting = still
            if not running:
                continue
            done, _ = executor.wait_first(set(running))
            for fut in done:
                job = running.pop(fut)
                try:
                    res = fut.result()
                except Exception as exc:          # the worker itself died
                    res = {"hash": job["hash"], "kind": job["kind"], "label": job["label"],
                           "status": "failed", "seconds": 0.0,
                           "error": f"worker failed: {type(exc).__name__}: {exc}",
                           "traceback": ""}
                results[job["hash"]] = res
                stats["failed" if res["status"] != "ok" else "computed"] += 1
                bar and bar.update(1)
                if interrupt_after is not None and stats["computed"] >= interrupt_after:
                    raise KeyboardInterrupt("interrupt_after reached (test hook)")
    except KeyboardInterrupt:
        stats["interrupted"] = True
        executor.close(cancel=True)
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


def _remove_temporaries(out):
    """Remove what jobs killed mid-way left (their temporary folders)."""
    import shutil
    jobs_dir = os.path.join(out, "jobs")
    if os.path.isdir(jobs_dir):
        for name in os.listdir(jobs_dir):
            if name.startswith(".tmp-"):
                shutil.rmtree(os.path.join(jobs_dir, name), ignore_errors=True)


def run_report(spec, out=None, executor="local", scheduler=None, workers=None, progress=True,
               interrupt_after=None, dask_processes=True):
    """Run the report for a checked spec (:func:`~brdfkit.report.load_spec`).

    Writes ``out`` (default ``reports/<name>/``): ``results.json``, CSV tables,
    ``index.html`` and figures, and returns the results dict.  Ctrl-C (or
    ``interrupt_after`` finished jobs, for tests) writes a consistent partial
    report, marked ``"partial": true``, and raises KeyboardInterrupt; the next
    run completes it, recomputing only unfinished jobs.
    """
    from .html import write_html
    out = out or default_out(spec)
    os.makedirs(out, exist_ok=True)
    _remove_temporaries(out)
    t0 = time.perf_counter()
    job_list = _jobs.plan(spec)
    kwargs = {"processes": dask_processes} if executor == "dask" else {}
    ex = make_executor(executor, spec["variant"], workers, scheduler, **kwargs)
    interrupted = None
    try:
        results, stats = execute(job_list, out, ex, progress, interrupt_after)
    except Interrupted as exc:
        results, stats, interrupted = exc.results, exc.stats, exc
    finally:
        if interrupted is None:
            ex.close()
    stats["executor"] = ex.name
    _remove_temporaries(out)
    doc = write_results(spec, job_list, results, stats, out, time.perf_counter() - t0,
                        partial=interrupted is not None)
    write_html(out)
    if interrupted is not None:
        raise KeyboardInterrupt(f"report interrupted; partial report in {out}")
    return doc

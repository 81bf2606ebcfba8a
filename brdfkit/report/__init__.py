"""``brdfkit report``: validate, render and study a set of materials; write a report.

Stage one runs jobs (:mod:`.jobs`, cached by content hash, on a local process
pool or Dask) and writes ``results.json`` and CSV tables (:mod:`.results`);
stage two renders ``index.html`` and its figures from ``results.json`` alone
(:mod:`.html`), so the page can be re-rendered without rerunning anything.

``run_report`` and ``load_spec`` are imported on first use (PEP 562): a report
worker imports :mod:`.jobs`, and with it this package, for every job it runs, and
needs neither the planner nor matplotlib, which :mod:`.run` and :mod:`.spec` bring
(0.6 s of every worker's start), unless one of its jobs draws.
"""

__all__ = ["run_report", "load_spec"]


def __getattr__(name):
    if name == "run_report":
        from .run import run_report
        return run_report
    if name == "load_spec":
        from .spec import load_spec
        return load_spec
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

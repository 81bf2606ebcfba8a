"""``brdfkit report``: validate, render and study a set of materials; write a report.

Stage one runs jobs (:mod:`.jobs`, cached by content hash, on a local process
pool or Dask) and writes ``results.json`` and CSV tables (:mod:`.results`);
stage two renders ``index.html`` and its figures from ``results.json`` alone
(:mod:`.html`), so the page can be re-rendered without rerunning anything.
"""

from .run import run_report
from .spec import load_spec

__all__ = ["run_report", "load_spec"]

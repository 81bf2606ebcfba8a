"""What a report folder holds, and the only files brdfkit removes from it.

A report writes into ``--out`` and, on later runs, removes what is stale: job folders
the spec no longer names, figures of removed materials, corrupt cached jobs.  It
removes **only files it wrote**, known from its records, never a file it cannot
account for (as make's ``clean`` removes its targets, not the directory):

* a job folder ``jobs/<hash>/``: the files its ``manifest.json`` (or its
  ``result.json``) lists, and those two; anything else there is the user's, and the
  folder is kept (renamed ``jobs/<hash>.kept`` when its name is needed) with a
  warning naming it;
* a figure: only one that the folder's mark (:data:`MARK`, written at the end of
  every run) lists as written by an earlier run.

The mark is written when a run takes the folder (so that a killed run's folder is
still a report) and again at its end.  A folder that is neither empty nor a brdfkit
report (no :data:`MARK`, no ``results.json`` and ``index.html`` of a report written
before marks existed, no finished job folder) is
refused before any work (exit 2) unless ``--force``; with ``--force`` the report
is written into it, and still removes nothing it did not write.
"""

import json
import os

from .. import __version__
from ..errors import ParameterError
from ..io import MANIFEST, atomic_write_json, warn
from .lock import LOCK_NAME

#: The mark of a report folder: which brdfkit wrote it, and the figures it wrote.
MARK = ".brdfkit-report.json"


def _legacy_report(out):
    """A report written before marks: results.json (a report's) and index.html."""
    try:
        with open(os.path.join(out, "results.json"), encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, ValueError):
        return False
    return (isinstance(doc, dict) and {"spec", "materials", "run"} <= set(doc)
            and os.path.isfile(os.path.join(out, "index.html")))


def _has_job_folders(out):
    """A ``jobs/`` folder holding a finished brdfkit job (16 hex digits, a manifest):
    a run killed before it wrote anything else."""
    jobs = os.path.join(out, "jobs")
    try:
        names = os.listdir(jobs)
    except OSError:
        return False
    return any(len(n) == 16 and all(c in "0123456789abcdef" for c in n)
               and os.path.isfile(os.path.join(jobs, n, MANIFEST)) for n in names)


def is_report(out):
    return (os.path.isfile(os.path.join(out, MARK)) or _legacy_report(out)
            or _has_job_folders(out))


def check_folder(out, force=False):
    """Raise ParameterError unless ``out`` is missing, empty, a brdfkit report, or
    ``force`` is given."""
    if force or not os.path.isdir(out):
        return
    entries = [e for e in os.listdir(out) if e != LOCK_NAME]
    if entries and not is_report(out):
        raise ParameterError("--out", out, "an empty folder or a brdfkit report's (this one "
                                           "holds other files; --force writes the report "
                                           "into it, removing only files brdfkit wrote)")


def written_figures(out):
    """The figures (``figures/<name>.png``) the folder's mark lists, as a set."""
    try:
        with open(os.path.join(out, MARK), encoding="utf-8") as f:
            figures = json.load(f).get("figures", [])
    except (OSError, ValueError, AttributeError):
        return set()
    return {os.path.normpath(p) for p in figures if isinstance(p, str)
            and os.path.normpath(p).startswith("figures" + os.sep)}


def write_mark(out, figures):
    atomic_write_json(os.path.join(out, MARK), {"brdfkit": __version__,
                                                "figures": sorted(figures)})


def _listed(folder):
    """The files of a job folder that brdfkit wrote, by its manifest and result."""
    names = {MANIFEST, "result.json"}
    try:
        with open(os.path.join(folder, MANIFEST), encoding="utf-8") as f:
            names |= set(json.load(f)["files"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    try:
        with open(os.path.join(folder, "result.json"), encoding="utf-8") as f:
            prefix = f"jobs/{os.path.basename(folder)}/"
            names |= {v[len(prefix):] for v in json.load(f)["files"].values()
                      if isinstance(v, str) and v.startswith(prefix)}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    return {os.path.normpath(n) for n in names if isinstance(n, str)}


def remove_job_folder(folder, warn_=warn):
    """Remove what brdfkit wrote in the job folder ``folder``; returns True when the
    folder is gone.  Files it did not write are kept: the folder is renamed
    ``<folder>.kept`` (so that the job can write its own again) and a warning names
    it."""
    listed = _listed(folder)
    for name in listed:
        path = os.path.join(folder, name)
        if os.path.isfile(path) or os.path.islink(path):
            try:
                os.unlink(path)
            except OSError:
                pass
    for root, dirs, _ in os.walk(folder, topdown=False):
        for d in dirs:
            try:
                os.rmdir(os.path.join(root, d))
            except OSError:
                pass
    try:
        os.rmdir(folder)
        return True
    except OSError:
        pass
    if not os.path.exists(folder):
        return True
    kept = folder + ".kept"
    n = 1
    while os.path.exists(kept):
        n += 1
        kept = f"{folder}.kept-{n}"
    try:
        os.rename(folder, kept)
    except OSError:
        kept = folder
    warn_(f"kept files brdfkit did not write: {kept}")
    return False

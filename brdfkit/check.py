"""``brdfkit check``: validate materials and tabulate the results.

The library functions here raise; :mod:`brdfkit.cli` maps errors to exit codes.
"""

from . import materials as _materials
from .plugins import import_plugin_file  # noqa: F401  (was defined here; one for every command)
from .validate import CHECKS, validate
from .validate.record import worst


def check_material(material, seed=0, significance=0.01, checks=tuple(CHECKS), options=None,
                   tolerance=None, strict=False):
    """Validate one :class:`~brdfkit.materials.Material`; returns its JSON record.

    ``verdict`` is the worst check verdict; ``passed`` is False on a ``fail``
    (and, with ``strict``, on a ``warn``).
    """
    bsdf = material.load()
    results = validate(bsdf, checks=checks, seed=seed, significance=significance,
                       options=options, tolerance=tolerance)
    verdict = worst(r.verdict for r in results.values())
    return {"material": material.name, "bsdf": material.spec, "verdict": verdict,
            "passed": verdict in ("pass", "skipped") or (verdict == "warn" and not strict),
            "checks": {name: r.to_dict() for name, r in results.items()}}


def check_materials(names, seed=0, significance=0.01, checks=tuple(CHECKS), tolerance=None,
                    strict=False):
    """Resolve and load every material first (so bad input fails before any work),
    then validate each.  Returns the list of records."""
    mats = [_materials.resolve(n) for n in names]
    for m in mats:
        m.load()
    return [check_material(m, seed, significance, checks, tolerance=tolerance, strict=strict)
            for m in mats]


def check_material_alone(material, seed=0, significance=0.01, checks=tuple(CHECKS),
                         tolerance=None, strict=False):
    """:func:`check_material` for a material that may raise: never raises for a failure
    of the material itself (it does for Ctrl-C, and for brdfkit's own errors: bad input
    or environment).  When the whole check raises, each
    check runs on its own (with the significance share it has in the whole check)
    and one that raises gets ``verdict: "error"`` with its ``error`` (type and
    message) and ``traceback``; the record's ``verdict`` is then ``"error"`` and
    ``passed`` False."""
    import traceback

    from .errors import BrdfkitError
    from .validate import significance_shares
    try:
        return check_material(material, seed=seed, significance=significance, checks=checks,
                              tolerance=tolerance, strict=strict)
    except BrdfkitError:                # bad input or environment (a scalar variant): exit 2
        raise
    except Exception:
        pass
    shares = significance_shares(checks, significance)
    out = {}
    try:
        bsdf = material.load()
    except Exception as exc:
        bsdf, load_error = None, (exc, traceback.format_exc())
    for name in checks:
        try:
            if bsdf is None:
                raise load_error[0]
            options = {name: {"significance": shares[name]}} if name in shares else None
            out[name] = validate(bsdf, checks=[name], seed=seed, significance=significance,
                                 options=options, tolerance=tolerance)[name].to_dict()
        except BrdfkitError:
            raise
        except Exception as exc:
            msg = f"{type(exc).__name__}: {exc}"
            out[name] = {"passed": False, "verdict": "error", "summary": f"error: {msg}",
                         "error": msg, "traceback": load_error[1] if bsdf is None
                         else traceback.format_exc()}
    verdicts = [c["verdict"] for c in out.values()]
    verdict = "error" if "error" in verdicts else worst(verdicts)
    return {"material": material.name, "bsdf": material.spec, "verdict": verdict,
            "passed": verdict in ("pass", "skipped") or (verdict == "warn" and not strict),
            "checks": out}


def uses_plugins(material, names):
    """Whether ``material``'s BSDF (at any depth: a blend, a twosided) is of a type in
    ``names``."""
    import re

    def walk(x):
        if isinstance(x, dict):
            return x.get("type") in names or any(walk(v) for v in x.values())
        if isinstance(x, (list, tuple)):
            return any(walk(v) for v in x)
        if isinstance(x, str) and "<" in x:            # an XML material's text
            return any(t in names for t in re.findall(r'type\s*=\s*["\']([^"\']+)', x))
        return False
    return walk(material.spec)


class Isolated:
    """Checks of materials made by the user's plugin files, each in a child process
    (one, reused: :class:`brdfkit.pool.ProcessPool`), so that a plugin that crashes
    the process (``os.abort()``, a segfault) fails its own material only: the record
    then has ``verdict: "error"`` naming the signal, and the other materials' results
    are printed and written.  Built-in and catalog materials stay in this process:
    the common case pays no start-up."""

    def __init__(self, variant, records):
        import os

        from .pool import ProcessPool, init_worker
        self.setup = (variant, list(records))
        self.pool = ProcessPool(init_worker, (*self.setup, os.getpid()), 1)

    def check(self, material, **kwargs):
        from .pool import JobCrashed
        fut = self.pool.submit(_check_kw, material, kwargs, self.setup)
        self.pool.wait_first({fut})
        try:
            return self.pool.result(fut)
        except JobCrashed as exc:
            msg = str(exc).replace("the worker process running this job",
                                   f"the process checking {material.name!r}")
            return {"material": material.name, "bsdf": material.spec, "verdict": "error",
                    "passed": False,
                    "checks": {"process": {"passed": False, "verdict": "error",
                                           "summary": f"error: {msg}", "error": msg}}}

    def close(self, cancel=False):
        self.pool.close(cancel)


def _check_kw(material, kwargs, setup):
    """In the child: the variant and plugins (again, so that a failure there is this
    check's error), then the check."""
    from .plugins import ensure_variant
    ensure_variant(*setup, param="--import")
    return check_material_alone(material, **kwargs)


LABELS = {"pass": "pass", "skipped": "skipped", "warn": "warn", "fail": "FAIL",
          "error": "error"}


def format_table(records, name_width=0, header=True):
    """One row per material and check: pass / warn / FAIL and the key figure."""
    rows = [("material".ljust(name_width), "check", "result", "key figure")]
    for rec in records:
        for name, c in rec["checks"].items():
            verdict = c.get("verdict", "pass" if c["passed"] else "fail")
            rows.append((rec["material"], name, LABELS[verdict], c["summary"]))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    widths[1:3] = [len("reciprocity"), len("result")]
    lines = []
    for i, r in enumerate(rows):
        if i == 0 and not header:
            continue
        lines.append("  ".join(r[j].ljust(widths[j]) for j in range(3)) + "  " + r[3])
        if i == 0:
            lines.append("  ".join("-" * w for w in widths) + "  " + "-" * 10)
    return "\n".join(lines)


def parse_tolerances(items):
    """``["energy=0.02", ...]`` -> ``{"energy": 0.02}``, checked by
    :func:`brdfkit.validate.tolerances`."""
    from .errors import ParameterError
    from .validate import tolerances
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise ParameterError("--tolerance", item, "CHECK=VALUE, e.g. energy=0.02")
        out[name.strip()] = value.strip()
    tolerances(out)             # raises on a bad name or value
    return {k: float(v) for k, v in out.items()}

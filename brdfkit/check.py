"""``brdfkit check``: validate materials and tabulate the results.

The library functions here raise; :mod:`brdfkit.cli` maps errors to exit codes.
"""

import runpy

from . import materials as _materials
from .errors import ParameterError
from .validate import CHECKS, validate


def import_plugin_file(path):
    """Run a user's Python file (after the variant is set), e.g. to register a BSDF."""
    import os
    if not os.path.isfile(path):
        raise ParameterError("--import", path, "an existing Python file")
    try:
        runpy.run_path(path, run_name="__brdfkit_import__")
    except Exception as exc:
        raise ParameterError("--import", path,
                             f"a file that runs without error (it raised "
                             f"{type(exc).__name__}: {exc})") from None


def check_material(material, seed=0, significance=0.01, checks=tuple(CHECKS), options=None):
    """Validate one :class:`~brdfkit.materials.Material`; returns its JSON record."""
    bsdf = material.load()
    results = validate(bsdf, checks=checks, seed=seed, significance=significance,
                       options=options)
    return {"material": material.name, "bsdf": material.spec,
            "passed": all(r.passed for r in results.values()),
            "checks": {name: r.to_dict() for name, r in results.items()}}


def check_materials(names, seed=0, significance=0.01, checks=tuple(CHECKS)):
    """Resolve and load every material first (so bad input fails before any work),
    then validate each.  Returns the list of records."""
    mats = [_materials.resolve(n) for n in names]
    for m in mats:
        m.load()
    return [check_material(m, seed, significance, checks) for m in mats]


def format_table(records, name_width=0, header=True):
    """One row per material and check: pass/FAIL and the key figure."""
    rows = [("material".ljust(name_width), "check", "result", "key figure")]
    for rec in records:
        for name, c in rec["checks"].items():
            rows.append((rec["material"], name, "pass" if c["passed"] else "FAIL", c["summary"]))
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

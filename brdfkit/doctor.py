"""``brdfkit doctor``: what this machine offers brdfkit."""

import importlib.metadata
import os
import platform

from . import libllvm
from .errors import EnvironmentProblem
from .variant import SUPPORTED_VARIANTS, working_variants

PACKAGES = ("brdfkit", "mitsuba", "drjit", "numpy", "matplotlib", "scipy", "flip-evaluator")


def versions():
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def diagnose():
    """A dict of facts: versions, libLLVM, working variants, CUDA, CPU vector width."""
    facts = {"versions": versions(), "cpu": platform.processor() or platform.machine(),
             "cpu_vector_width": libllvm.cpu_vector_width(), "avx512": libllvm.has_avx512()}
    try:
        facts["libllvm"] = libllvm.find_libllvm()
    except EnvironmentProblem as exc:
        facts["libllvm"] = None
        facts["libllvm_problem"] = str(exc)
    # Every library found, each with its probe verdict (cached per file).
    facts["libllvm_candidates"] = [
        {"path": v["path"], "version": v["version"], "usable": v["ok"], "why_not": v["reason"],
         "probed": v["probed"]} for v in libllvm.verdicts()]
    facts["env_DRJIT_LIBLLVM_PATH"] = os.environ.get(libllvm.ENV_VAR)
    facts["variants_working"] = working_variants(SUPPORTED_VARIANTS)
    facts["cuda_available"] = any(v.startswith("cuda_") for v in facts["variants_working"])
    return facts


def format_report(facts):
    v = facts["versions"]
    lines = ["brdfkit doctor", ""]
    lines += [f"  {k:<16}{v[k]}" for k in v]
    lines += ["", f"  libLLVM in use   {facts['libllvm'] or 'none usable'}"
              + (f"  (from {libllvm.ENV_VAR})" if facts["env_DRJIT_LIBLLVM_PATH"] else "")]
    if facts.get("libllvm_problem"):
        lines.append(f"    {facts['libllvm_problem']}")
    for c in facts["libllvm_candidates"]:
        if c["usable"]:
            state = "passes the probe"
        else:
            state = f"{'fails the probe' if c['probed'] else 'not probed'}: {c['why_not']}"
        mark = "*" if c["path"] == facts["libllvm"] else " "
        lines.append(f"  {mark} found {c['path']} ({state})")
    lines += ["", f"  variants working {', '.join(facts['variants_working']) or 'none'}",
              f"  CUDA available   {'yes' if facts['cuda_available'] else 'no'}",
              f"  CPU              {facts['cpu']}",
              f"  vector width     {facts['cpu_vector_width']}"]
    return "\n".join(lines)

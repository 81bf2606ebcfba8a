"""``brdfkit doctor``: what this machine offers brdfkit."""

import importlib.metadata
import os
import platform

from . import libllvm
from .errors import EnvironmentProblem
from .variant import SUPPORTED_VARIANTS, working_variants

PACKAGES = ("brdfkit", "mitsuba", "drjit", "numpy", "matplotlib", "colour-science")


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
    facts["libllvm_candidates"] = [
        {"path": p, "version": v, "usable": libllvm.why_unusable(v) is None,
         "why_not": libllvm.why_unusable(v)} for p, v in libllvm.candidates()]
    facts["env_DRJIT_LIBLLVM_PATH"] = os.environ.get(libllvm.ENV_VAR)
    facts["variants_working"] = working_variants(SUPPORTED_VARIANTS)
    facts["cuda_available"] = any(v.startswith("cuda_") for v in facts["variants_working"])
    return facts


def format_report(facts):
    v = facts["versions"]
    lines = ["brdfkit doctor", ""]
    lines += [f"  {k:<16}{v[k]}" for k in v]
    lines += ["", f"  libLLVM in use   {facts['libllvm'] or 'none usable'}"]
    if facts.get("libllvm_problem"):
        lines.append(f"    {facts['libllvm_problem']}")
    for c in facts["libllvm_candidates"]:
        state = "usable" if c["usable"] else f"skipped: {c['why_not']}"
        lines.append(f"    found {c['path']} ({state})")
    lines += ["", f"  variants working {', '.join(facts['variants_working']) or 'none'}",
              f"  CUDA available   {'yes' if facts['cuda_available'] else 'no'}",
              f"  CPU              {facts['cpu']}",
              f"  vector width     {facts['cpu_vector_width']}"]
    return "\n".join(lines)

"""Wall time of the default report, cold and warm, and where the time went.

* cold: ``brdfkit report`` with ``HOME`` and ``XDG_CACHE_HOME`` in a fresh empty
  folder, so that Dr.Jit's kernel cache (``~/.drjit``), matplotlib's font cache and
  brdfkit's libLLVM verdicts start empty: what a user's first run costs;
* warm: the same command again with that home (kernel cache filled by the cold run)
  into a new, empty output folder: every job is computed again, no kernel compiled.

For each run: the wall time of the command, and the job time by kind (the seconds
each job took in its worker, summed: two workers share the wall time), with the
kernel compilation the render jobs measured themselves; cold minus warm per kind is
what compiling (and loading) kernels cost there.

Budgets (2 cores): cold <= 120 s, warm <= 90 s.

Usage: python benchmarks/report_budget.py [--keep DIR]
"""

import argparse
import collections
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

from brdfkit.libllvm import cpu_name, cpu_vector_width

BUDGETS = {"cold": 120.0, "warm": 90.0}


def run_report(home, out):
    env = dict(os.environ, HOME=home, XDG_CACHE_HOME=os.path.join(home, ".cache"))
    for var in ("BRDFKIT_LIBLLVM_PASSED",):
        env.pop(var, None)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "brdfkit.cli", "report", "--out", out],
                       env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode not in (0, 1):
        sys.exit(f"report failed (exit {r.returncode}):\n{r.stderr[-3000:]}")
    return wall, r


def job_times(out):
    """{kind: (jobs, seconds)}, and the render jobs' own compile seconds."""
    by_kind = collections.defaultdict(lambda: [0, 0.0])
    compile_s = 0.0
    for path in glob.glob(os.path.join(out, "jobs", "*", "result.json")):
        with open(path, encoding="utf-8") as f:
            res = json.load(f)
        by_kind[res["kind"]][0] += 1
        by_kind[res["kind"]][1] += res["seconds"]
        compile_s += float((res.get("data") or {}).get("compile_seconds") or 0.0)
    return dict(by_kind), compile_s


def describe(name, wall, out):
    kinds, compile_s = job_times(out)
    total = sum(s for _, s in kinds.values())
    budget = BUDGETS[name]
    print(f"{name}: {wall:6.1f} s wall (budget {budget:g} s: "
          f"{'met' if wall <= budget else 'MISSED'}); {total:.1f} s of job time on the workers")
    for kind, (n, s) in sorted(kinds.items(), key=lambda kv: -kv[1][1]):
        print(f"    {kind:<10} {n:4d} jobs {s:7.1f} s")
    print(f"    (render jobs' own kernel compilation: {compile_s:.1f} s)")
    return kinds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", help="keep the homes and reports in this folder")
    args = ap.parse_args(argv)
    base = args.keep or tempfile.mkdtemp(prefix="brdfkit-budget-")
    os.makedirs(base, exist_ok=True)
    home = os.path.join(base, "home")
    os.makedirs(home, exist_ok=True)
    print(f"machine: {os.cpu_count()} cores; {cpu_name()}; {cpu_vector_width()}")
    seen = {}
    for name in ("cold", "warm"):
        out = os.path.join(base, f"report-{name}")
        shutil.rmtree(out, ignore_errors=True)
        wall, _ = run_report(home, out)
        seen[name] = describe(name, wall, out)
    print("cold - warm job time per kind (kernel compilation and loading):")
    for kind in seen["cold"]:
        d = seen["cold"][kind][1] - seen["warm"].get(kind, (0, 0.0))[1]
        print(f"    {kind:<10} {d:+7.1f} s")
    if not args.keep:
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Speed of a default ``brdfkit check`` of one material, and its BSDF evaluation rate
against a bare vectorised ``eval`` loop measured in the same run.

* whole check: wall time of ``check_material`` (all four checks, default settings),
  after one warm-up check so that Dr.Jit's kernel cache is warm; median of ``--runs``.
* evaluation rate inside the check: BSDF queries (eval, pdf or sample of one
  direction each) divided by the wall time of the whole check, and divided by the
  time spent in the query calls alone (numpy conversion included).
* bare loop: ``bsdf.eval`` on 2^20 random direction pairs already in Dr.Jit arrays,
  evaluated and read back to numpy, median of 7.

* ``mitsuba.chi2`` side by side: Mitsuba's own chi-square test (its
  ``BSDFAdapter`` and ``SphericalDomain``, 10^6 samples) at the three incidence
  angles of our sampling check (0, 45, 80 degrees), for the same BSDF, median of
  ``--runs``; printed with the ratio whole check / chi2 (our check tests four laws,
  chi2 one: the shape of ``sample`` against ``pdf``).

Targets: a whole four-law check of a reflection-only material within 0.5 s on a
2-core machine and about 3x ``mitsuba.chi2``'s three-angle run (a BSDF with
transmission is validated from both sides over the whole sphere, about twice the
work: target 1 s); the validator's evaluation rate within 2x of the bare loop.  The rate compared is the one inside the check's
BSDF calls (how fast the check evaluates); the rate over the whole check's wall
time is printed too, and is lower by the check's own work (chi-square histograms
and pdf tabulation, domain maps, reductions).

Usage: python benchmarks/check_speed.py [MATERIAL ...] [--runs N]
(default materials: phong-normalized ggx-0.1 beckmann-0.1 roughplastic roughdielectric)
"""

import argparse
import statistics
import sys
import time

import numpy as np

import brdfkit
from brdfkit.check import check_material
from brdfkit.materials import resolve


def bare_rate(bsdf, n=1 << 20, repeats=7):
    import drjit as dr
    import mitsuba as mi
    from brdfkit.validate import query
    gen = np.random.default_rng(0)
    wi = query.spherical(np.arccos(gen.random(n)), 2 * np.pi * gen.random(n))
    wo = query.spherical(np.arccos(gen.random(n)), 2 * np.pi * gen.random(n))
    si, wo_ = query.interaction(wi), query.directions(wo)
    dr.eval(si, wo_)
    ctx = mi.BSDFContext()
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        np.array(bsdf.eval(ctx, si, wo_))
        times.append(time.perf_counter() - t0)
    return n / statistics.median(times[1:])


DEFAULT_MATERIALS = ["phong-normalized", "ggx-0.1", "beckmann-0.1", "roughplastic",
                     "roughdielectric"]


def mitsuba_chi2_seconds(spec, runs, angles=(0.0, 45.0, 80.0)):
    """Median wall time of ``mitsuba.chi2``'s test at ``angles`` for a plugin dict
    (None when the BSDF cannot be given as a dict, e.g. an XML file)."""
    from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain
    import contextlib
    import io
    if not isinstance(spec, dict):
        return None

    def once():
        for th in angles:
            t = np.radians(th)
            sample, pdf = BSDFAdapter(spec["type"], spec, wi=[float(np.sin(t)), 0.0,
                                                              float(np.cos(t))])
            test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample,
                                 pdf_func=pdf, sample_dim=3)
            with contextlib.redirect_stdout(io.StringIO()):
                test.run()
    once()                                       # warm the kernel cache
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        once()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("materials", nargs="*", default=DEFAULT_MATERIALS)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--variant", default="llvm_ad_rgb")
    args = ap.parse_args(argv)
    brdfkit.set_variant(args.variant)
    for name in args.materials:
        measure(name, args)
    return 0


def measure(name, args):
    import mitsuba as mi
    from brdfkit.validate import query
    mat = resolve(name)
    check_material(mat)                         # warm the kernel cache
    walls, rates_wall, rates_query = [], [], []
    for _ in range(args.runs):
        query.reset_stats()
        t0 = time.perf_counter()
        rec = check_material(mat)
        wall = time.perf_counter() - t0
        walls.append(wall)
        rates_wall.append(query.STATS["queries"] / wall)
        rates_query.append(query.STATS["queries"] / query.STATS["seconds"])
    bsdf = mat.load()
    transmissive = bool(bsdf.m_flags & int(mi.BSDFFlags.Transmission))
    bare = bare_rate(bsdf)
    wall, rw, rq = (statistics.median(x) for x in (walls, rates_wall, rates_query))
    print(f"material {name}, variant {args.variant}, {args.runs} runs (median), "
          f"verdict={rec['verdict']}")
    budget = 1.0 if transmissive else 0.5
    target = f"target <= {budget:g} s: {'met' if wall <= budget else 'MISSED'}"
    print(f"  whole check            {wall:6.2f} s   ({target})")
    chi2 = mitsuba_chi2_seconds(mat.spec, args.runs)
    if chi2:
        # "about 3x mitsuba.chi2" is the reflection-only budget of 0.5 s restated; a
        # transmissive material (both sides of the sphere) has its 1 s budget alone
        aim = "no ratio target: its budget is 1 s" if transmissive else "target about 3"
        print(f"  mitsuba.chi2, 3 angles {chi2:6.2f} s   (one law; whole check / chi2 = "
              f"{wall / chi2:.1f}, {aim})")
    print(f"  queries per check      {query.STATS['queries'] / 1e6:6.1f} M")
    print(f"  rate over the check    {rw / 1e6:6.2f} M/s")
    print(f"  rate inside queries    {rq / 1e6:6.2f} M/s")
    print(f"  bare eval loop         {bare / 1e6:6.2f} M/s")
    print(f"  bare / inside ratio    {bare / rq:6.2f}   (target <= 2: "
          f"{'met' if bare / rq <= 2 else 'MISSED'})")
    print(f"  bare / whole ratio     {bare / rw:6.2f}   (the check's own work included)")


if __name__ == "__main__":
    sys.exit(main())

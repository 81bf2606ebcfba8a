"""Render time of brdfkit's Python plugins against Mitsuba's C++ plugins.

Pairs, in the same scene (``directional``: a sphere under one light) and variant
(llvm_ad_rgb by default):

* ``lambert`` against ``diffuse`` (both reflectance 0.8);
* ``phong`` (normalized, n = 40) against ``roughconductor`` (GGX, alpha = 0.2).

Each pair is rendered alternately A B A B ..., ``--pairs`` times (default 9)
after one warm-up render of each, whose kernel-compile time is reported on its
own line.  Times exclude kernel compilation (see :mod:`brdfkit.render`).  The
printed ratio is median(A) / median(B); the target is <= 1.05.

Usage: python benchmarks/plugin_overhead.py [--pairs N] [--spp N] [--res N] [--variant V]
"""

import argparse
import statistics
import sys

import brdfkit
from brdfkit.materials import resolve
from brdfkit.render import render

PAIRS = [
    ("lambert", {"type": "lambert", "reflectance": 0.8},
     "diffuse", {"type": "diffuse", "reflectance": 0.8}),
    ("phong n=40", {"type": "phong", "exponent": 40},
     "roughconductor ggx a=0.2", {"type": "roughconductor", "distribution": "ggx",
                                  "alpha": 0.2}),
]
TARGET = 1.05


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=9)
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--scene", default="directional")
    ap.add_argument("--variant", default="llvm_ad_rgb")
    args = ap.parse_args(argv)
    if args.pairs < 5:
        ap.error("--pairs must be >= 5 (the median needs enough pairs)")
    brdfkit.set_variant(args.variant)
    print(f"scene {args.scene}, {args.res}x{args.res}, {args.spp} spp, variant {args.variant}, "
          f"{args.pairs} alternating pairs, median of each")
    worst = 0.0
    for name_a, spec_a, name_b, spec_b in PAIRS:
        a, b = resolve(spec_a), resolve(spec_b)
        warm = [render(args.scene, m, args.spp, args.res, seed=0, progress=False) for m in (a, b)]
        print(f"  compile (first render): {name_a} {warm[0].compile_seconds:.3f} s, "
              f"{name_b} {warm[1].compile_seconds:.3f} s"
              + ("  (0: found in Dr.Jit's on-disk kernel cache)"
                 if min(w.compile_seconds for w in warm) == 0 else ""))
        times = {name_a: [], name_b: []}
        for k in range(args.pairs):
            for name, m in ((name_a, a), (name_b, b)):
                times[name].append(render(args.scene, m, args.spp, args.res, seed=k + 1,
                                          progress=False).seconds)
        ma, mb = statistics.median(times[name_a]), statistics.median(times[name_b])
        ratio = ma / mb
        worst = max(worst, ratio)
        print(f"  {name_a:<12} {ma * 1e3:8.1f} ms   {name_b:<26} {mb * 1e3:8.1f} ms   "
              f"ratio {ratio:.3f}  (target <= {TARGET})")
    print(f"worst ratio {worst:.3f}: {'meets' if worst <= TARGET else 'MISSES'} the target")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Render throughput of every catalog material in every scene, against Mitsuba's
``diffuse`` in the same run.

For each scene, each material (and ``diffuse``) is rendered once to warm the kernel
cache, then ``--repeats`` times alternating with ``diffuse``; the printed figure is
the median samples per second (pixels x spp / seconds, kernel compilation
excluded) and its ratio to ``diffuse``'s median.

Usage: python benchmarks/render_throughput.py [--spp N] [--res N] [--repeats N]
"""

import argparse
import statistics
import sys

import brdfkit
from brdfkit import scenes
from brdfkit.materials import CATALOG, resolve
from brdfkit.render import render


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=128)
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--variant", default="llvm_ad_rgb")
    args = ap.parse_args(argv)
    brdfkit.set_variant(args.variant)
    base = resolve("diffuse")
    print(f"{args.res}x{args.res}, {args.spp} spp, {args.variant}, median of {args.repeats} "
          f"(alternating with diffuse); Msamples/s and ratio to diffuse")
    names = [n for n in CATALOG if n != "diffuse"]
    print(f"{'scene':<12}{'diffuse':>9}" + "".join(f"{n:>18}" for n in names))
    for scene in scenes.available():
        row = []
        ref_times = []
        for name in names:
            m = resolve(name)
            for x in (m, base):
                render(scene, x, args.spp, args.res, progress=False)
            t_m, t_b = [], []
            for k in range(args.repeats):
                t_m.append(render(scene, m, args.spp, args.res, seed=k, progress=False).seconds)
                t_b.append(render(scene, base, args.spp, args.res, seed=k,
                                  progress=False).seconds)
            samples = args.spp * args.res ** 2
            rate_m = samples / statistics.median(t_m)
            rate_b = samples / statistics.median(t_b)
            ref_times += t_b
            row.append(f"{rate_m / 1e6:9.1f} ({rate_m / rate_b:4.2f})")
        diffuse_rate = args.spp * args.res ** 2 / statistics.median(ref_times) / 1e6
        print(f"{scene:<12}{diffuse_rate:9.1f}" + "".join(f"{c:>18}" for c in row))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How fast this machine runs now: a fixed workload of Mitsuba's and numpy's code, timed.

The standard machine is a 2-core virtual machine on a shared host, whose speed swings by
30-50 % within an hour (docs/performance.md).  A budget in seconds is then met or missed
by the hour as much as by the code.  So the budget benchmarks time this probe in the
same run, before and after what they measure, and print each of their times twice: as
measured, and at the standard machine's reference speed, that is multiplied by
``REFERENCE_SECONDS / probe``.

The probe runs none of brdfkit's code, so that no change to brdfkit changes it:

* ``jit``: ``mi.render`` of a built-in scene (a sphere of Mitsuba's ``roughconductor``
  over a ``diffuse`` floor, a constant environment, the path tracer to depth 4), 64 x 64
  pixels at 256 spp, with one Dr.Jit thread as in the report's workers; its kernels are
  compiled by a first render that is not timed;
* ``python``: a fixed loop of small numpy operations and Python bookkeeping, like the
  rounds of the validator's cubatures.

Each part is the median of 5 runs; the probe is their sum.  It runs in two child
processes at once (``python benchmarks/machine_speed.py --json``), one per core, as the
report's two workers load both, and their times are averaged.

Usage: python benchmarks/machine_speed.py [--json]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

#: The probe's seconds on the standard machine (2 cores of an AMD EPYC Zen 3 with AVX2),
#: median of the runs in docs/performance.md ("The machine's speed").
REFERENCE_SECONDS = 0.57

SCENE = {
    "type": "scene",
    "integrator": {"type": "path", "max_depth": 4},
    "sensor": {"type": "perspective", "fov": 40,
               "to_world": None,          # filled in below (needs mitsuba)
               "film": {"type": "hdrfilm", "width": 64, "height": 64,
                        "rfilter": {"type": "box"}},
               "sampler": {"type": "independent", "sample_count": 256}},
    "sphere": {"type": "sphere", "radius": 1.0,
               "bsdf": {"type": "roughconductor", "distribution": "ggx", "alpha": 0.2}},
    "floor": {"type": "rectangle", "to_world": None,
              "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
    "light": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
}


def _median_seconds(fn, runs=5):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def jit_seconds():
    import drjit as dr
    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(1)
    T = mi.ScalarTransform4f
    scene = dict(SCENE)
    scene["sensor"] = dict(SCENE["sensor"], to_world=T().look_at(origin=[0, -5, 2],
                                                                 target=[0, 0, 0], up=[0, 0, 1]))
    scene["floor"] = dict(SCENE["floor"], to_world=T().translate([0, 0, -1]).scale(5))
    scene = mi.load_dict(scene)

    def render():
        dr.eval(mi.render(scene, seed=0))
        dr.sync_thread()
    render()
    return _median_seconds(render)


def python_seconds():
    import numpy as np
    gen = np.random.default_rng(0)
    boxes = gen.random((5000, 4))

    def rounds():
        b = boxes
        total = 0.0
        for _ in range(720):
            err = np.abs(np.sin(3 * b[:, 0]) * np.cos(2 * b[:, 2])) * (b[:, 1] - b[:, 0] + 1)
            order = np.argsort(err)
            keep = order[: len(order) // 2]
            split = order[len(order) // 2:]
            half = b[split].copy()
            half[:, 1] = 0.5 * (half[:, 0] + half[:, 1])
            b = np.concatenate([b[keep], half])
            total += float(np.cumsum(err)[-1])
            cells = {}
            for i in range(400):                # bookkeeping in Python, as the cubature's
                cells[i % 37] = cells.get(i % 37, 0.0) + float(err[i])
        return total
    rounds()
    return _median_seconds(rounds)


def measure():
    """``{"jit": s, "python": s, "probe": s}`` in this process."""
    jit, py = jit_seconds(), python_seconds()
    return {"jit": jit, "python": py, "probe": jit + py}


def probe(copies=2):
    """The probe in ``copies`` child processes at once (one per core of the standard
    machine: the report's two workers and the check's two threads load both), their
    times averaged: a dict as :func:`measure`'s, with ``speed`` (reference / probe:
    above 1, the machine is faster now than at the reference)."""
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    procs = [subprocess.Popen([sys.executable, os.path.abspath(__file__), "--json"], env=env,
                              stdout=subprocess.PIPE, text=True) for _ in range(copies)]
    runs = []
    for p in procs:
        out, _ = p.communicate()
        if p.returncode:
            raise RuntimeError(f"the machine-speed probe failed (exit {p.returncode})")
        runs.append(json.loads(out.strip().splitlines()[-1]))
    res = {k: statistics.fmean(r[k] for r in runs) for k in runs[0]}
    res["speed"] = REFERENCE_SECONDS / res["probe"]
    return res


def at_reference(seconds, probes):
    """``seconds`` measured between ``probes`` (their dicts) as they would be at the
    reference speed: scaled by the mean probe time against the reference."""
    mean = statistics.fmean(p["probe"] for p in probes)
    return seconds * REFERENCE_SECONDS / mean


def describe(p):
    return (f"probe {p['probe']:.3f} s (render {p['jit']:.3f} s, numpy {p['python']:.3f} s): "
            f"{p['speed']:.2f}x the reference speed")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="measure here, print one JSON line")
    args = ap.parse_args(argv)
    if args.json:
        print(json.dumps(measure()))
        return 0
    print(describe(probe()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

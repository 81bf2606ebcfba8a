"""The merl plugin's cost against the analytic BSDF it tabulates, in one run.

``roughconductor`` (GGX alpha 0.2, F = 1) is written as a MERL table
(:func:`brdfkit.measured.write_merl`), then both are timed side by side in the same
variant: a bare vectorised ``eval`` of 2^20 direction pairs (median of ``--repeats``),
and renders of the same scene alternating A B A B (``--pairs``, median of each; kernel
compilation excluded, as in ``plugin_overhead.py``), for each merl sampling.  Printed:
the ratios merl / roughconductor (no target yet: issue 20 asks for the figure).  Then
the same eval in ``llvm_ad_spectral`` (the table's spectra: eight texels upsampled per
lookup), with the load time (the upsampling of every texel).

Then the measured study's cost per job on that table: each default model's (material,
model) part (:func:`brdfkit.studies.measured.run_part`) without a scene (the BRDF-space
fit alone) and with ``--scene`` (res 32, 256 spp: the study's defaults), and the timing
part of that scene; the parts run one after another in this process (the reference's
converged render is memoised after the first part, as in a report's worker).

Usage: python benchmarks/merl_cost.py [--pairs N] [--spp N] [--res N] [--scene NAME]
       [--no-study]
"""

import argparse
import os
import statistics
import tempfile
import time

import numpy as np

import brdfkit
from brdfkit.materials import resolve
from brdfkit.measured import write_merl
from brdfkit.render import render

GGX = {"type": "roughconductor", "distribution": "ggx", "alpha": 0.2, "material": "none"}


def eval_seconds(bsdf, repeats):
    import drjit as dr
    import mitsuba as mi

    from brdfkit.validate import query
    rng = np.random.default_rng(0)
    n = 1 << 20

    def hemi():
        z = rng.random(n)
        r, p = np.sqrt(1 - z * z), 2 * np.pi * rng.random(n)
        return np.stack([r * np.cos(p), r * np.sin(p), z], -1)
    si, wo = query.interaction(hemi()), query.directions(hemi())
    ctx = mi.BSDFContext()
    out = []
    for _ in range(repeats + 1):
        t = time.perf_counter()
        v = bsdf.eval(ctx, si, wo)
        dr.eval(v)
        dr.sync_thread()
        out.append(time.perf_counter() - t)
    return statistics.median(out[1:])          # the first compiles


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=7)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--scene", default="point")
    ap.add_argument("--no-study", action="store_true", help="skip the study's cost")
    args = ap.parse_args(argv)
    brdfkit.set_variant("llvm_ad_rgb")
    path = os.path.join(tempfile.mkdtemp(), "ggx-0.2.binary")
    t = time.perf_counter()
    write_merl(GGX, path)
    print(f"tabulating GGX alpha 0.2: {time.perf_counter() - t:.2f} s")
    ref = resolve(GGX)
    e_ref = eval_seconds(ref.load(), args.repeats)
    for sampling in ("cosine", "importance"):
        t = time.perf_counter()
        merl = resolve({"type": "merl", "filename": path, "sampling": sampling})
        bsdf = merl.load()
        load = time.perf_counter() - t
        e = eval_seconds(bsdf, args.repeats)
        print(f"merl ({sampling}): load {load:.2f} s; eval of 2^20 pairs {e * 1e3:.1f} ms "
              f"against roughconductor's {e_ref * 1e3:.1f} ms: ratio {e / e_ref:.2f}")
        for m in (merl, ref):
            render(args.scene, m, args.spp, args.res, seed=0, progress=False)   # compile
        times = {"merl": [], "ref": []}
        for k in range(args.pairs):
            for name, m in (("merl", merl), ("ref", ref)):
                times[name].append(render(args.scene, m, args.spp, args.res, seed=k + 1,
                                          progress=False).seconds)
        a, b = statistics.median(times["merl"]), statistics.median(times["ref"])
        print(f"  render {args.scene} {args.res}x{args.res} {args.spp} spp: merl {a:.3f} s, "
              f"roughconductor {b:.3f} s: ratio {a / b:.2f}")
    spectral(path, args.repeats)
    if not args.no_study:
        study_cost(path, args.scene)


def spectral(path, repeats):
    """merl's eval against roughconductor's in llvm_ad_spectral, and its load time."""
    brdfkit.set_variant("llvm_ad_spectral")
    t = time.perf_counter()
    bsdf = resolve({"type": "merl", "filename": path}).load()
    load = time.perf_counter() - t
    e, e_ref = eval_seconds(bsdf, repeats), eval_seconds(resolve(GGX).load(), repeats)
    print(f"llvm_ad_spectral: merl load {load:.2f} s; eval of 2^20 pairs {e * 1e3:.1f} ms "
          f"against roughconductor's {e_ref * 1e3:.1f} ms: ratio {e / e_ref:.2f}")
    brdfkit.set_variant("llvm_ad_rgb")


def study_cost(path, scene):
    """Seconds of each (material, model) part of the measured study, without and with a
    scene, and of the scene's timing part."""
    from brdfkit.studies import measured
    refs = measured.measured_materials([path])
    rows = []
    for with_scene in (None, (scene,)):
        config = measured.Config(references=refs, scene=with_scene)
        secs = {}
        for part in measured.parts(config):
            t = time.perf_counter()
            measured.run_part(config, part)
            secs[part["label"]] = time.perf_counter() - t
        fits = {k.split(" / ")[1]: v for k, v in secs.items() if " / " in k}
        rows.append((with_scene, fits, {k: v for k, v in secs.items() if " / " not in k}))
    for with_scene, fits, timing in rows:
        where = f"with scene {scene}" if with_scene else "BRDF space only"
        print(f"study measured, one (material, model) job, {where}: median "
              f"{statistics.median(fits.values()):.2f} s, max {max(fits.values()):.2f} s "
              f"over {len(fits)} models (" + ", ".join(f"{m} {v:.2f}" for m, v in fits.items())
              + ")" + "".join(f"; {k}: {v:.2f} s" for k, v in timing.items()))


if __name__ == "__main__":
    main()

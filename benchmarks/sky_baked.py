"""What baking the ``sunsky`` scene's emitter into an ``envmap`` changes: image error and
render time, per material (the measurement behind ``scenes/sky.xml``, which ships such a
bake: 512 x 256, 8 x 8 directions per pixel, ``scripts/bake_sky.py``).

The sky of ``scenes/sunsky.xml`` (Mitsuba's ``sunsky`` at the scene's defaults) is
evaluated on a latitude-longitude grid (:func:`brdfkit.scenes.bake_environment`,
Mitsuba's ``envmap`` convention), ``--ss`` x ``--ss`` directions per pixel averaged, and
written as an EXR; the scene is then the same XML with that ``envmap`` in place of the
``sunsky``.  Per material, with one Dr.Jit thread (as in the report's workers):

* the mean ΔE2000 of the baked scene's render against the sunsky's over the pixels
  where the material is seen, both at ``--spp`` with the noise of both removed
  (:func:`brdfkit.metrics.denoised`), and the ratio of their mean radiance there;
* the fastest of three 64-spp renders at 128² in each (kernel compilation excluded).

Usage: python benchmarks/sky_baked.py [--width 512] [--ss 8] [--spp 1024] [--out DIR]
"""

import argparse
import os
import re
import tempfile

import brdfkit

MATERIALS = ("lambert", "orennayar-0.3", "phong-normalized", "blinnphong-160", "ggx-0.1",
             "beckmann-0.1", "gold-ggx-0.2", "ward-aniso")


def sunsky_xml():
    """scenes/sunsky.xml with its ``<default>`` values written in (a loadable scene)."""
    from brdfkit import scenes
    xml = scenes.scene_xml("sunsky")
    for name, value in scenes.defaults("sunsky").items():
        xml = xml.replace(f"${name}", str(value))
    return xml


def bake(width, ss, path):
    """The sunsky's radiance on a width x width/2 lat-long grid, written to ``path``."""
    from brdfkit import scenes
    from brdfkit.render import write_exr
    write_exr(path, scenes.bake_environment("sunsky", width, ss))
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--ss", type=int, default=8)
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--out", help="keep the EXR and the scene here")
    args = ap.parse_args(argv)
    brdfkit.set_variant("llvm_ad_rgb")
    import drjit as dr

    from brdfkit import materials, metrics
    from brdfkit.render import render
    out = args.out or tempfile.mkdtemp(prefix="brdfkit-sky-")
    os.makedirs(out, exist_ok=True)
    exr = bake(args.width, args.ss, os.path.join(out, "sky.exr"))
    scene = os.path.join(out, "sky-baked.xml")
    with open(scene, "w", encoding="utf-8") as f:
        f.write(re.sub(r'<emitter type="sunsky">.*?</emitter>',
                       f'<emitter type="envmap"><string name="filename" value="{exr}"/>'
                       f'</emitter>', sunsky_xml(), flags=re.S))
    print(f"baked {args.width} x {args.width // 2}, {args.ss}^2 directions per pixel: "
          f"{os.path.getsize(exr) / 1e6:.1f} MB; {args.spp} spp renders compared")
    dr.set_thread_count(1)
    for name in MATERIALS:
        m = materials.resolve(name)
        a = render("sunsky", m, spp=args.spp, res=128, seed=1, progress=False, noise=True)
        b = render(scene, m, spp=args.spp, res=128, seed=2, progress=False, noise=True)
        d = metrics.denoised(b.image, a.image, b.variance, a.variance, b.noise, a.noise,
                             mask=a.mask)
        ratio = float((b.image * a.mask[..., None]).sum() / (a.image * a.mask[..., None]).sum())
        t_sky, t_baked = (min(render(s, m, spp=64, res=128, seed=k, progress=False).seconds
                              for k in range(3)) for s in ("sunsky", scene))
        print(f"{name:22s} ΔE2000 {d['delta_e2000_mean']:.2f} noise removed (raw "
              f"{d['delta_e2000_mean_raw']:.2f}, noise floor {d['delta_e2000_noise']:.2f}), "
              f"mean radiance x{ratio:.4f}; 64 spp: sunsky {t_sky:.3f} s, baked "
              f"{t_baked:.3f} s ({t_baked / t_sky:.2f})")


if __name__ == "__main__":
    main()

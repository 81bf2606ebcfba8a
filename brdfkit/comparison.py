"""``brdfkit render``: render materials in a scene, side by side, against a reference.

Output layout under ``out``::

    <material>/image.exr, image.png, render.json   one folder per material
    panel.png                                      labelled side-by-side panel
    reference/image.exr, image.png, render.json    with --reference (a converged render)
    <material>/difference.png                      false-colour CIEDE2000 map, colour bar
    comparison.json                                settings, timings and metrics
"""

import os
import re

from . import metrics as _metrics
from . import plots
from .errors import ParameterError
from .io import atomic_write_json
from .render import RenderResult, check_settings, render, reference, srgb8, write_outputs

#: Reference spp when none is given: 16x the test spp, at least 1024.
def default_reference_spp(spp):
    return max(1024, 16 * spp)


def folder_name(name):
    """A file-system-safe folder name for a material label."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_")[:80] or "material"


def compare_to_reference(image, ref, label, folder):
    """Metrics of ``image`` against ``ref``; writes ``folder/difference.png``."""
    fig, _ = plots.difference(image, ref, label)
    plots.save(fig, os.path.join(folder, "difference.png"))
    return _metrics.compare(image, ref)


def run_comparison(scene, mats, out, spp=64, res=128, seed=0, reference_material=None,
                   reference_spp=None, cache_dir=None, progress=True):
    """Render every material, write the images, panel and (with a reference) metrics.

    Returns the dict written to ``comparison.json``.
    """
    check_settings(spp, res)
    names = [folder_name(m.name) for m in mats]
    if len(set(names)) != len(names):
        raise ParameterError("MATERIAL", [m.name for m in mats], "distinct materials")
    for m in mats + ([reference_material] if reference_material else []):
        m.load()
    os.makedirs(out, exist_ok=True)
    records, results = [], []
    for m, name in zip(mats, names):
        res_ = render(scene, m, spp=spp, res=res, seed=seed, progress=progress)
        write_outputs(res_, os.path.join(out, name))
        results.append(res_)
        records.append({**res_.record(), "folder": name, "bsdf": m.spec})
    fig, _ = plots.panel([srgb8(r.image) for r in results], [m.name for m in mats],
                         title=f"{os.path.basename(str(scene))}: {spp} spp, {res}x{res}")
    plots.save(fig, os.path.join(out, "panel.png"))
    summary = {"scene": str(scene), "spp": spp, "res": res, "seed": seed,
               "materials": records, "reference": None}
    if reference_material is not None:
        rspp = reference_spp or default_reference_spp(spp)
        ref_img, ref_path, cached = reference(scene, reference_material, res, rspp,
                                              cache_dir=cache_dir, seed=seed,
                                              progress=progress)
        summary["reference"] = {"material": reference_material.name, "spp": rspp,
                                "cache": ref_path, "cached": cached,
                                "bsdf": reference_material.spec}
        write_outputs(RenderResult(ref_img, str(scene), reference_material.name, rspp, res,
                                   seed, results[0].variant, float("nan"), float("nan"),
                                   {"cache": ref_path}), os.path.join(out, "reference"))
        for rec, r in zip(records, results):
            rec["metrics"] = compare_to_reference(r.image, ref_img,
                                                  f"{r.material} vs {reference_material.name}",
                                                  os.path.join(out, rec["folder"]))
    atomic_write_json(os.path.join(out, "comparison.json"), summary)
    return summary


def format_summary(summary):
    lines = []
    has_ref = summary["reference"] is not None
    head = f"{'material':<28}{'seconds':>9}{'compile':>9}{'Msamples/s':>11}"
    if has_ref:
        head += f"{'relMSE':>10}{'RMSE':>9}{'dE mean':>9}{'dE p95':>8}{'FLIP':>7}"
    lines.append(head)
    for rec in summary["materials"]:
        row = (f"{rec['material'][:27]:<28}{rec['seconds']:>9.3f}{rec['compile_seconds']:>9.3f}"
               f"{rec['samples_per_second'] / 1e6:>11.2f}")
        if has_ref:
            m = rec["metrics"]
            row += (f"{m['relmse']:>10.2e}{m['rmse']:>9.4f}{m['delta_e2000_mean']:>9.3f}"
                    f"{m['delta_e2000_p95']:>8.2f}{m['flip']:>7.4f}")
        lines.append(row)
    if has_ref:
        r = summary["reference"]
        lines.append(f"reference: {r['material']} at {r['spp']} spp "
                     f"({'cached' if r['cached'] else 'rendered'}: {r['cache']})")
    return "\n".join(lines)

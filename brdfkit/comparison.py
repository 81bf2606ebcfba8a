"""``brdfkit render``: render materials in a scene, side by side, against a reference.

Output layout under ``out``::

    <material>/image.exr, image.png, render.json   one folder per material
    panel.png                                      labelled side-by-side panel
    reference/image.exr, image.png, render.json    with --reference (a converged render)
    <material>/difference.png                      CIEDE2000 map (fixed scale 0-10)
    comparison.json                                settings, timings and metrics
"""

import os
import re

import numpy as np

from . import metrics as _metrics
from . import plots
from .errors import ParameterError
from .io import atomic_write_json
from .materials import Material
from .render import (RenderResult, check_settings, reference, reference_noise, render, srgb8,
                     write_outputs)

#: Reference spp when none is given: 16x the test spp, at least 1024.
def default_reference_spp(spp):
    return max(1024, 16 * spp)


def folder_name(name):
    """A file-system-safe folder name for a material label."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_")[:80] or "material"


def check_distinct_names(materials, param="materials"):
    """Raise ParameterError naming both when two materials have the same name or
    names that map to the same file name / page anchor."""
    seen = {}
    for m in materials:
        key = folder_name(m.name).lower()
        if key in seen:
            other = seen[key]
            why = "the same name" if other == m.name else \
                f"names that map to the same file name and anchor {folder_name(m.name)!r}"
            raise ParameterError(param, [other, m.name],
                                 f"materials with distinct names ({other!r} and {m.name!r} "
                                 f"have {why}; rename one)")
        seen[key] = m.name


def compare_to_reference(image, ref, label, folder, mask=None, legend=True, noise=None,
                         metrics=tuple(_metrics.METRICS)):
    """Metrics of ``image`` against ``ref`` over the pixels of ``mask`` (where the
    material is seen, :func:`brdfkit.render.material_mask`; all pixels when None);
    writes ``folder/difference.png``, the ΔE2000 map on the fixed scale of
    :func:`brdfkit.plots.difference_image` (``legend``: its label and colour bar in
    the image; a page gives one legend for all its maps instead).  ``noise``:
    ``(variance of image, of ref, noise image of image, of ref)``, for the errors with
    the noise of both removed (``metrics["denoised"]``, :func:`brdfkit.metrics.denoised`).
    ``metrics``: the names computed (:data:`brdfkit.metrics.METRICS`; all by default)."""
    image, ref = np.asarray(image, np.float64), np.asarray(ref, np.float64)
    bad = ~(np.isfinite(image).all(axis=-1) & np.isfinite(ref).all(axis=-1))
    de = _metrics.delta_e2000_map(np.where(bad[..., None], 0.0, image),
                                  np.where(bad[..., None], 0.0, ref), mask)
    plots.save_image(plots.difference_image(np.where(bad, np.nan, de), mask, label,
                                            legend=legend),
                     os.path.join(folder, "difference.png"))
    if bad.any():       # a metric of an image with NaN is NaN: said, not hidden
        de = None
    out = _metrics.compare(image, ref, metrics=metrics, delta_e_map=de, mask=mask)
    if noise is not None and all(x is not None for x in noise) and not bad.any():
        out["denoised"] = _metrics.denoised(image, ref, *noise, mask=mask, delta_e_map=de)
    return out


#: Names in a comparison folder that a material's folder must not take.
RESERVED = ("reference", "panel.png", "comparison.json")


def _error_record(material, folder, exc):
    import traceback
    return {"material": material.name, "folder": folder, "bsdf": material.spec,
            "status": "error", "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc()}


def run_comparison(scene, mats, out, spp=64, res=128, seed=0, reference_material=None,
                   reference_spp=None, cache_dir=None, progress=True):
    """Render every material, write the images, panel and (with a reference) metrics.

    Returns the dict written to ``comparison.json``.  A material whose render raises
    fails alone: its record has ``status: "error"`` with the error and traceback, and
    the others are rendered and compared (``summary["errors"]`` counts them; so does
    a reference that cannot be rendered, whose record then has ``status: "error"``).
    """
    check_settings(spp, res)
    check_distinct_names(mats, "MATERIAL")
    names = [folder_name(m.name) for m in mats]
    for m, name in zip(mats, names):
        if reference_material is not None and name.lower() in RESERVED or \
                name.lower() in RESERVED[1:]:
            raise ParameterError("MATERIAL", m.name, f"a name other than {name!r} (the "
                                 "comparison folder uses it)")
    for m in mats + ([reference_material] if reference_material else []):
        m.load()
    os.makedirs(out, exist_ok=True)
    records, results = [], []
    for m, name in zip(mats, names):
        try:
            res_ = render(scene, m, spp=spp, res=res, seed=seed, progress=progress,
                          noise=reference_material is not None)
            write_outputs(res_, os.path.join(out, name))
        except Exception as exc:
            records.append(_error_record(m, name, exc))
            results.append(None)
            continue
        results.append(res_)
        records.append({**res_.record(), "folder": name, "bsdf": m.spec, "status": "ok"})
    ok = [(m, r) for m, r in zip(mats, results) if r is not None]
    if ok:
        fig, _ = plots.panel([srgb8(r.image) for _, r in ok], [m.name for m, _ in ok],
                             title=f"{os.path.basename(str(scene))}: {spp} spp, "
                                   f"{ok[0][1].image.shape[1]}x{ok[0][1].image.shape[0]}")
        plots.save(fig, os.path.join(out, "panel.png"))
    summary = {"scene": str(scene), "spp": spp, "res": res, "seed": seed,
               "materials": records, "reference": None}
    if reference_material is not None:
        rspp = reference_spp or default_reference_spp(spp)
        try:
            ref_img, ref_path, cached = reference(scene, reference_material, res, rspp,
                                                  cache_dir=cache_dir, seed=seed,
                                                  progress=progress)
        except Exception as exc:
            summary["reference"] = {**_error_record(reference_material, "reference", exc),
                                    "spp": rspp}
            ref_img = None
        if ref_img is not None:
            ref_var, ref_noise = reference_noise(ref_path)
            summary["reference"] = {"material": reference_material.name, "spp": rspp,
                                    "cache": ref_path, "cached": cached,
                                    "bsdf": reference_material.spec, "status": "ok"}
            import mitsuba as mi
            write_outputs(RenderResult(ref_img, str(scene), reference_material.name, rspp, res,
                                       seed, mi.variant(), float("nan"), float("nan"),
                                       {"cache": ref_path}), os.path.join(out, "reference"))
            for rec, r in zip(records, results):
                if r is None:
                    continue
                try:
                    rec["metrics"] = compare_to_reference(
                        r.image, ref_img, f"{r.material} vs {reference_material.name}",
                        os.path.join(out, rec["folder"]), mask=r.mask,
                        noise=(r.variance, ref_var, r.noise, ref_noise))
                except Exception as exc:
                    rec.update({k: v for k, v in _error_record(
                        Material(rec["material"], rec["bsdf"]), rec["folder"], exc).items()
                        if k in ("status", "error", "traceback")})
    summary["errors"] = sum(r.get("status") == "error" for r in records) + \
        (1 if (summary["reference"] or {}).get("status") == "error" else 0)
    atomic_write_json(os.path.join(out, "comparison.json"), summary)
    return summary


def _num(x, fmt):
    """``x`` formatted, or ``nan`` / ``inf`` / ``-`` for non-finite and missing values."""
    if x is None:
        return "-"
    try:
        return format(x, fmt)
    except (TypeError, ValueError):
        return str(x)


def format_summary(summary):
    lines = []
    ref = summary["reference"]
    has_ref = ref is not None and ref.get("status", "ok") == "ok"
    head = f"{'material':<28}{'seconds':>9}{'compile':>9}{'Msamples/s':>11}"
    if has_ref:
        head += (f"{'relMSE':>10}{'RMSE':>9}{'dE mean':>9}{'dE p95':>8}{'FLIP':>7}"
                 f"{'dE noise-free':>15}{'noise floor':>13}")
    lines.append(head)
    for rec in summary["materials"]:
        if rec.get("status") == "error" and "seconds" not in rec:
            lines.append(f"{rec['material'][:27]:<28}error: {rec['error']}")
            continue
        row = (f"{rec['material'][:27]:<28}{_num(rec['seconds'], '>9.3f')}"
               f"{_num(rec['compile_seconds'], '>9.3f')}"
               f"{_num(rec['samples_per_second'] / 1e6, '>11.2f')}")
        if rec.get("status") == "error":
            row += f"  error: {rec['error']}"
        elif has_ref:
            m = rec["metrics"]
            row += (f"{_num(m['relmse'], '>10.2e')}{_num(m['rmse'], '>9.4f')}"
                    f"{_num(m['delta_e2000_mean'], '>9.3f')}"
                    f"{_num(m['delta_e2000_p95'], '>8.2f')}{_num(m['flip'], '>7.4f')}")
            dn = m.get("denoised") or {}
            row += (f"{_num(dn.get('delta_e2000_mean'), '>15.1f')}"
                    f"{_num(dn.get('delta_e2000_noise'), '>13.1f')}")
        lines.append(row)
    if has_ref:
        lines.append(f"reference: {ref['material']} at {ref['spp']} spp "
                     f"({'cached' if ref['cached'] else 'rendered'}: {ref['cache']})")
    elif ref is not None:
        lines.append(f"reference: {ref['material']}: error: {ref['error']}")
    return "\n".join(lines)

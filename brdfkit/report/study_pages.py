"""Every study's section of the report page: ``PAGES = {name: fn(data, out) -> str}``.

``data`` is the study's result as ``results.json`` holds it (the study's ``run`` data
with ``files``, its figures' paths relative to the report folder); ``out`` is the
report folder.  The studies (:mod:`brdfkit.studies`) compute; the report owns every
page, so no study imports :mod:`brdfkit.report`.
"""

import os

from ..studies.base import pm
from ..studies.cost import finite_number
from ..studies.fit import fitted_params, reference_alpha
from ..studies.measured import fastest_notes
from .markup import DE_FMT, esc, figures_html, num


def _conv_figures(files):
    """The convergence charts at a readable width (the page's default figure width is
    for thumbnails)."""
    figs = "".join(f'<figure><img src="{esc(p)}" alt="{esc(k)}" style="max-width:100%;'
                   f'width:{1150 if k == "error_time" else 900}px"></figure>'
                   for k, p in (files or {}).items())
    return f'<div class="figs" style="flex-direction:column">{figs}</div>' if figs else ""


def _conv_group_line(data, g):
    series = data["series"]
    ref = g["reference"]
    if not g.get("exact"):
        return ""
    parts = []
    for i in g["series"]:
        s = series[i]
        b = s.get("bias_floor")
        if s["material"] == ref or not b:
            continue
        t, t_max = s.get("crossover_seconds"), s.get("crossover_seconds_max")
        bound = f" (at most {num(t_max, '.2g')} s)" if t_max is not None and \
            (t is None or t_max > t) else ""
        if t is None:
            when = "no crossover resolved (floor within its noise, or the exact model " \
                   "slower per error)" + bound
        elif t == 0:
            when = f"{esc(ref)} is the better buy at any time{bound}"
        else:
            when = f"{esc(ref)} is the better buy after t* = {num(t, '.2g')} s{bound}"
        parts.append(f"<li><b>{esc(s['material'])}</b> / {esc(s['strategy'])}: floor relMSE "
                     f"{_plusminus(b['relmse'], b['relmse_stderr'])}, ΔE2000 "
                     f"{num(b['delta_e_mean'], DE_FMT)}; {when}</li>")
    return (f"<p>Against <b>{esc(ref)}</b> (exact, {esc(g.get('exact_strategy') or '?')}):"
            f"</p><ul>{''.join(parts)}</ul>") if parts else ""


def convergence(data, out):
    target = data.get("target", 1e-3)
    spps = ", ".join(map(str, data["series"][0]["spp"])) if data["series"] else "?"
    rows = []
    for s in data["series"]:
        b = s.get("bias_floor") or {}
        sps, spread = s.get("seconds_per_spp"), s.get("seconds_per_spp_spread")
        us = _plusminus(sps, spread, 1e6)
        tte = s.get("time_to_error")
        tte_cell = _plusminus(tte, s.get("time_to_error_spread")) if tte is not None else \
            f"<span class='FAIL' title='relMSE does not fall as 1/spp'>never (slope " \
            f"{num(s.get('slope'), '.2f')})</span>"
        if s.get("reference"):
            tv = s.get("time_to_target_vs_reference")
            tv_cell = num(tv, ".2g") if tv is not None else "never (floor above target)" \
                if b and b.get("relmse", 0) >= target else num(None)
            t, t_max = s.get("crossover_seconds"), s.get("crossover_seconds_max")
            cross = ("–" if t is None else num(t, ".2g")) + \
                (f" (≤ {num(t_max, '.2g')})" if t_max is not None and
                 (t is None or t_max > t) else "")
            acc = (f"<td>{esc(s['reference'])}</td><td class='num'>"
                   f"{_plusminus(b.get('relmse'), b.get('relmse_stderr'))}</td><td class='num'>"
                   f"{num(b.get('delta_e_mean'), DE_FMT)}</td><td class='num'>{tv_cell}</td>"
                   f"<td class='num'>{cross}</td>")
        else:
            acc = "<td></td><td></td><td></td><td></td><td></td>"
        rows.append(f"<tr><td>{esc(s['material'])}</td><td>{esc(s['strategy'])}</td>"
                    f"<td class='num'>{num(s.get('slope'), '.2f')}</td>"
                    f"<td class='num'>{_noise_constant(s)}</td>"
                    f"<td class='num'>{us}</td><td class='num'>{tte_cell}</td>{acc}</tr>")
    rows += [f"<tr><td>{esc(e['material'])}</td><td class='error' colspan='11'>error: "
             f"{esc(e['error'])}</td></tr>" for e in data.get("errors", [])]
    groups = "".join(_conv_group_line(data, g) for g in data.get("groups", []))
    note = (f"<p><b>Cost</b> is the time to a noise target: seconds to relMSE {target:g} = "
            f"c / {target:g} × seconds per spp, where c is the noise constant of relMSE = "
            f"c/spp (geometric mean of relMSE × spp at {esc(spps)} spp, against the "
            f"material's own converged image of at least {data.get('reference_spp')} "
            f"spp, its measured noise taken out) and seconds per spp the median of "
            f"{data.get('repeats', '?')} renders of at least {data.get('min_seconds', 0.25)} s "
            f"each at {data.get('res')}² (± half their range, or their standard deviation "
            f"pooled over all the study's timed renders where larger). <b>Accuracy</b> is the bias "
            f"floor against an exact reference: the converged images' relMSE (± standard "
            f"error over pixels) and mean ΔE2000 with both images' measured noise taken out. "
            f"A candidate's total error after t seconds is floor + k/t, the exact model's "
            f"k<sub>exact</sub>/t; after t* = (k<sub>exact</sub> − k)/floor the exact model "
            f"is the better buy (in parentheses: the latest t* within two standard errors "
            f"of k, k<sub>exact</sub> and the floor). Pareto fronts are per reference. "
            f"BSDF-only sampling cannot hit a point light (studio, point): it never "
            f"converges there.</p>")
    return (f"<h2 id='study-convergence'>Study: convergence in {esc(data['scene'])}</h2>{note}"
            f"{groups}{_conv_figures(data.get('files'))}"
            f"<table><tr><th>material</th><th>strategy</th><th>log-log slope</th>"
            f"<th>noise constant c</th><th>µs per spp</th><th>s to relMSE {target:g}</th>"
            f"<th>exact reference</th><th>floor relMSE</th><th>floor ΔE2000</th>"
            f"<th>s to relMSE {target:g} against it</th><th>t* (s)</th></tr>"
            f"{''.join(rows)}</table>")


def stability_counts(points):
    """``{(model, variant): {state: count}}`` over the study's points, in their order."""
    out = {}
    for p in points:
        key = (str(p.get("model")), str(p.get("variant")))
        cell = out.setdefault(key, {})
        cell[p.get("state")] = cell.get(p.get("state"), 0) + 1
    return out


def _state_class(state):
    """A count's colour: none for ok, grey for float32 (not testable), red otherwise."""
    return {"ok": "", "float32": " notrun"}.get(state, " FAIL")


def stability(data, out):
    """Per model and variant the count of grid points in each state (the answer at a
    glance), the maps, and every point that is not ok in a folded table."""
    from ..studies.stability import STATES
    figs = figures_html(data.get("files"))
    points = data.get("points") or []
    counts = stability_counts(points)
    states = list(STATES) + sorted({st for c in counts.values() for st in c} - set(STATES),
                                   key=str)
    head = "".join(f"<th>{esc(st)}</th>" for st in states)
    rows = []
    for (model, variant), c in counts.items():
        cells = "".join(f'<td class="num{_state_class(st) if c.get(st) else ""}">'
                        f'{c.get(st, 0) or ""}</td>' for st in states)
        rows.append(f"<tr><td>{esc(model)}</td><td>{esc(variant)}</td>"
                    f'<td class="num">{sum(c.values())}</td>{cells}</tr>')
    bad = [p for p in points if p.get("state") != "ok"]
    detail = "".join(f"<tr><td>{esc(p['model'])}</td><td>{esc(p['variant'])}</td>"
                     f"<td>{esc(p['parameter'])} = {num(p['value'], 'g')}</td>"
                     f"<td>{num(p['theta_deg'], 'g')}°</td>"
                     f"<td class='{_state_class(p['state']).strip()}'>{esc(p['state'])}"
                     f"</td></tr>" for p in bad)
    folded = (f"<details><summary>The {len(bad)} points that are not ok, one per row"
              f"</summary><table><tr><th>model</th><th>variant</th><th>parameter</th>"
              f"<th>θi</th><th>state</th></tr>{detail}</table></details>" if bad else "")
    return (f"<h2 id='study-stability'>Study: stability</h2><p>States: ok, variance (relative "
            f"standard error above {data['variance_limit']}), sampling (chi-square, mass, pdf "
            f"or weight test fails), bias (the Monte Carlo albedo from "
            f"{data.get('samples', 4096)} samples disagrees with the quadrature of eval by "
            f"more than 1 %), energy (albedo above 1 by more than 1 %), non-finite, float32 "
            f"(a lobe narrower than float32 resolves: not testable).</p>"
            f"<table><tr><th>model</th><th>variant</th><th>points</th>{head}</tr>"
            f"{''.join(rows)}</table>{figs}{folded}")


def _fitted(f):
    """The fitted parameters by name, each with the model's prediction from the
    reference's roughness where it has one (a record from before the registry has
    Phong's three at its top level)."""
    params = fitted_params(f)
    predicted = f.get("predicted") or ({"exponent": f["walter_mirror_exponent"]}
                                       if f.get("walter_mirror_exponent") else {})
    parts = [f"{esc(k)} {num(v, '.4g')}" + (f" ({num(predicted[k], '.4g')})"
                                           if k in predicted else "")
             for k, v in params.items()]
    tint = " · tinted by the reference's colour" if f.get("tint") else ""
    return "<br>".join(parts) + tint


def fit(data, out):
    rows, models_, predictions = [], [], []
    scened = any(f.get("scene") for f in data["fits"])
    extra = 2 if scened else 0
    for f in data["fits"]:
        model = f.get("model", "phong")
        models_.append(model)
        if f.get("prediction"):
            predictions.append(f"{model}: {f['prediction']}")
        head = (f"<tr><td>{esc(f['reference'])}</td>"
                f"<td class='num'>{num(reference_alpha(f))}</td><td>{esc(model)}</td>")
        if scened:
            head += (f"<td>{esc(f.get('space', 'brdf'))}</td>"
                     f"<td>{esc(f.get('scene') or '–')}</td>")
        if not f.get("converged", True):
            rows.append(f"{head}<td class='FAIL' colspan='{3 + (1 if scened else 0)}'>not "
                        f"converged: {esc(f.get('not_converged_reason'))}</td></tr>")
            continue
        clean = f.get("image_error_noise_free")
        image = ((f"<td class='num' title='raw {num(f.get('image_error'), DE_FMT)}, noise floor "
                  f"{num(f.get('image_error_floor'), DE_FMT)}'>{num(clean, DE_FMT)}</td>"
                  if clean is not None else
                  f"<td class='num'>{num(f.get('image_error'), '.2f')}</td>") if scened else "")
        rows.append(f"{head}<td>{_fitted(f)}</td>{image}<td class='num'>{num(f['error'])}</td>"
                    f"<td class='pass'>converged</td></tr>")
    for e in data.get("errors", []):
        where = f" ({esc(e.get('space'))}{', ' + esc(e['scene']) if e.get('scene') else ''})" \
            if e.get("space") else ""
        rows.append(f"<tr><td>{esc(e['material'])}</td><td></td><td></td><td class='error' "
                    f"colspan='{3 + extra + (1 if scened else 0)}'>error{where}: "
                    f"{esc(e['error'])}</td></tr>")
    names = ", ".join(dict.fromkeys(models_)) or "empirical models"
    note = (f"<p>In parentheses: the prediction from the reference's roughness "
            f"({esc('; '.join(dict.fromkeys(predictions)))}).</p>") if predictions else ""
    if scened:
        s = data.get("image_fit") or {}
        note += ("<p>Space <b>brdf</b>: the cos-weighted L2 fit of f cos θo up to θi = "
                 f"{num(data.get('max_theta'), 'g')}°. Space <b>image</b>: the same free "
                 "parameters and bounds fitted to the reference's converged image in the "
                 "scene by differentiable rendering (Mitsuba's prb integrator, one seed for "
                 "every iteration, L-BFGS-B), on a CIELAB-like tone curve (cube root of the "
                 "exposure-normalised image, linearised about the reference), started from the "
                 f"BRDF-space fit; {num(s.get('res'), 'g')}² pixels, {num(s.get('spp'), 'g')} "
                 f"spp per iteration, at most {num(s.get('iterations'), 'g')} iterations. "
                 "Image error: mean ΔE2000 of the fit's converged render against the "
                 f"reference's ({num(s.get('reference_spp'), 'g')} spp each). Relative loss: "
                 "each space's own.</p>")
    dis = data.get("disagreements") or []
    if dis:
        items = "".join(
            f"<li>{esc(d['reference'])} in {esc(d['scene'])}: "
            + ", ".join(f"{esc(k)} {num(v, '.3g')} → {num(d['image_params'].get(k), '.3g')}"
                        for k, v in d["brdf_params"].items()
                        if v != d["image_params"].get(k))
            + f"; image error {num(d['brdf_image_error'], '.2f')} → "
              f"{num(d['image_image_error'], '.2f')} ΔE2000, "
            + (_gain_text(d)) + "</li>" for d in dis)
        worst = max(dis, key=lambda d: d["image_error_gain"])
        note += (f"<p>Where the fits disagree (BRDF space → image space; the image fit "
                 f"starts from the BRDF fit and keeps it where it cannot lower the image "
                 f"error; a gain is significant beyond two standard errors, the two fits "
                 f"rendered with common random numbers):</p><ul>{items}</ul>"
                 f"<p>The largest gain: {esc(worst['reference'])} in {esc(worst['scene'])}, "
                 f"{_gain_text(worst)}.</p>")
    cols = ("<th>space</th><th>scene</th>" if scened else "")
    image_col = "<th>image error (ΔE2000, noise removed)</th>" if scened else ""
    files = data.get("files") or {}
    # the study's side-by-side renders: keys "image-fit {i} {kind}" (fit.IMAGE_RENDER)
    figs = {k: v for k, v in files.items() if not str(k).startswith("image-fit ")}
    return (f"<h2 id='study-fit'>Study: {esc(names)} fitted to physically based references"
            f"</h2>{figures_html(figs)}{note}{_fit_renders(data, files)}<table><tr>"
            f"<th>reference</th><th>α</th><th>model</th>{cols}<th>fitted (predicted)</th>"
            f"{image_col}<th>relative loss</th><th>fit</th></tr>{''.join(rows)}</table>")


def _fit_renders(data, files):
    """Reference | BRDF-space fit | image-space fit, a row per image fit, in its scene."""
    image_fits = [f for f in data["fits"] if f.get("space") == "image"]
    if not image_fits:
        return ""
    rows = []
    for i, g in enumerate(image_fits):
        brdf = next((f for f in data["fits"] if f.get("space", "brdf") == "brdf" and
                     f["reference"] == g["reference"] and f.get("scene") == g["scene"]), {})
        cells = []
        for kind, caption in (("reference", "reference"),
                              ("brdf", f"ΔE {num(brdf.get('image_error'), '.2f')}"),
                              ("image", f"ΔE {num(g.get('image_error'), '.2f')}")):
            rel = files.get(f"image-fit {i} {kind}")
            cells.append(f"<td><img src='{esc(rel)}' alt='{esc(kind)}'><br>{caption}</td>"
                         if rel else "<td>not converged</td>")
        rows.append(f"<tr><td>{esc(g['reference'])}<br>in {esc(g['scene'])}</td>"
                    f"{''.join(cells)}</tr>")
    return ("<table class='renders'><tr><th></th><th>reference</th><th>BRDF-space fit</th>"
            f"<th>image-space fit</th></tr>{''.join(rows)}</table>")


def _duration(seconds, spread=None):
    """Seconds as ms below 1 s, to the digits its spread supports
    (:func:`~brdfkit.studies.base.pm`); a missing value as "not timed".

    >>> _duration(0.02384, 0.0031), _duration(2.5, None)
    ('24 ± 3 ms', '2.5 s')
    """
    if seconds is None:
        return "<span title='beyond the tolerance: not timed'>not timed</span>"
    if not finite_number(seconds):
        return num(seconds)                 # NaN, inf or not a number: marked
    unit, k = ("ms", 1e3) if seconds < 1 else ("s", 1.0)
    return esc(pm(seconds * k, spread * k if finite_number(spread) else None, f" {unit}"))


def _noise_constant(series):
    """A series' noise constant c ± its standard error (``noise_constant_error`` is
    relative)."""
    c, rel = series.get("noise_constant"), series.get("noise_constant_error")
    return _plusminus(c, None if c is None or rel is None else abs(c) * rel)


def _plusminus(value, spread, scale=1.0):
    """``value ± spread`` (times ``scale``) to the digits the spread supports; "–" for
    a value not measured."""
    if value is None:
        return "–"
    if not finite_number(value):
        return num(value)                   # NaN, inf or not a number: marked
    spread = spread * scale if finite_number(spread) else None
    return esc(pm(value * scale, spread))



def _select_cells(data):
    """The matrix cells of a select result (one from a result written before the matrix:
    its top-level reference, scene, recommended and candidates)."""
    if "matrix" in data:
        return data["matrix"]
    return [{"reference": data.get("reference"), "scene": data.get("scene"),
             "recommended": data.get("recommended"), "candidates": data.get("candidates", [])}]


def _select_candidates(cell, data):
    rec = cell.get("recommended")
    rows = []
    for r in cell.get("candidates", []):
        mark = " <b>← recommended</b>" if rec and r["model"] == rec["model"] else ""
        exact = " (the reference's BRDF)" if r.get("exact") else ""
        same = (f"<br><small>same BSDF as: {esc(', '.join(r['same_as']))}</small>"
                if r.get("same_as") else "")
        why = (r.get("fit") or {}).get("why")
        if why:
            same += (f"<br><small class='warn'>fit not usable, never recommended: "
                     f"{esc(why)}</small>")
        ok = r["error"] is not None and r["error"] <= data["tolerance"] and not why
        per = _plusminus(r.get("seconds_per_spp"), r.get("seconds_per_spp_spread"), 1e6)
        c = _plusminus(r.get("noise_constant"), r.get("noise_constant_se"))
        rows.append(
            f"<tr><td>{esc(r['model'])}{exact}{mark}{same}</td>"
            f"<td class='num {'pass' if ok else ''}'>{num(r['error'], DE_FMT)}</td>"
            f"<td class='num'>{_duration(r.get('seconds'), r.get('seconds_spread'))}</td>"
            f"<td class='num'>{per}</td><td class='num'>{c}</td>"
            f"<td><small>{esc(r.get('code_path', ''))}</small></td></tr>")
    notes = []
    if cell.get("noise_floor") is not None:
        floor = num(cell["noise_floor"], DE_FMT)
        notes.append(f"noise floor of the converged renders: ΔE {floor}")
    if cell.get("same_as_reference"):
        notes.append("dropped, the reference itself: " + esc(", ".join(cell["same_as_reference"])))
    for n in cell.get("not_loadable", []):
        reason = str(n["reason"])
        short = reason if len(reason) <= 110 else "…" + reason[-110:]
        notes.append(f"dropped, not loadable: {esc(n['model'])} (<span title='{esc(reason)}'>"
                     f"{esc(short)}</span>)")
    if not rec:
        notes.append("No candidate is within the tolerance.")
    return (f"<table><tr><th>candidate</th><th>mean ΔE2000</th><th>seconds to relMSE "
            f"{num(data.get('target'), 'g')}</th><th>µs per spp</th><th>noise constant c "
            f"(relMSE × spp)</th><th>code path (timed once per scene)</th></tr>{''.join(rows)}"
            f"</table>" + (f"<p><small>{'; '.join(notes)}.</small></p>" if notes else ""))


def select(data, out):
    cells = _select_cells(data)
    refs = list(dict.fromkeys(c["reference"] for c in cells))
    scenes = list(dict.fromkeys(c["scene"] for c in cells))
    by = {(c["reference"], c["scene"]): c for c in cells}

    def cell_html(ref, scene):
        c = by.get((ref, scene))
        if c is None:
            return "<td class='error'>failed</td>"
        rec = c.get("recommended")
        if not rec:
            near = min((r for r in c.get("candidates", []) if r.get("error") is not None),
                       key=lambda r: r["error"], default=None)
            closest = (f"<br><small>closest: {esc(near['model'])}, ΔE "
                       f"{num(near['error'], DE_FMT)}</small>") if near else ""
            return f"<td class='notrun'>none within tolerance{closest}</td>"
        exact = " (exact)" if rec.get("exact") else ""
        fast = c.get("fastest") if isinstance(c.get("fastest"), dict) else {}
        faster = ""
        if fast and fast.get("model") != rec.get("model"):
            faster = (f"<br><small>fastest: {esc(fast['model'])}, "
                      f"{_plusminus(fast.get('speedup_over_simplest'), fast.get('speedup_spread'))}"
                      f"×</small>")
        flat = "<br><small><i>albedo only</i></small>" if c.get("albedo_only") else ""
        return (f"<td><b>{esc(rec['model'])}</b>{exact}<br><small>ΔE {num(rec['error'], DE_FMT)}"
                f" · {_duration(rec.get('seconds'), rec.get('seconds_spread'))}</small>"
                f"{faster}{flat}</td>")
    head = "".join(f"<th>{esc(s)}</th>" for s in scenes)
    matrix = "".join(f"<tr><th>{esc(r)}</th>{''.join(cell_html(r, s) for s in scenes)}</tr>"
                     for r in refs)
    details = "".join(
        f"<details><summary>{esc(c['reference'])} in {esc(c['scene'])}: "
        f"{esc(c['recommended']['model']) if c.get('recommended') else 'none within tolerance'}"
        f" ({len(c.get('candidates', []))} candidates)</summary>{_select_candidates(c, data)}"
        f"</details>" for c in cells)
    figs = "".join(f"<figure><img src='{esc(p)}' alt='{esc(k)}' style='max-width:100%'>"
                   f"</figure>" for k, p in (data.get("files") or {}).items())
    errors = "".join(f"<li class='error'>{esc(e['material'])}"
                     f"{' in ' + esc(e['scene']) if e.get('scene') else ''}: "
                     f"{esc(e['error'])}</li>" for e in data.get("errors", []))
    target = data.get("target")
    how = (f"<p>Each cell: the <b>simplest</b> model (Lambert &lt; Oren-Nayar, Phong, "
           f"Blinn-Phong &lt; microfacet models) whose converged render is within mean "
           f"ΔE2000 {num(data['tolerance'], 'g')} of the reference's (over the material's "
           f"pixels, noise removed), ties to the cheaper; and the <b>fastest</b> within the "
           f"tolerance with its speed-up over the simplest, by cost = seconds to reach relMSE "
           f"{num(target, 'g')} against its own converged image (seconds per spp from renders "
           f"of at least {num(data.get('min_seconds'), 'g')} s, times the spp its measured "
           f"noise needs), at {data.get('res')}² pixels. <i>Albedo only</i>: a scene lit "
           f"by a uniform environment alone shows only the directional albedo. Fits are "
           f"BRDF-space fits, one per reference.</p>") if target else ""
    return (f"<h2 id='study-select'>Study: model selection for {esc(', '.join(refs))} in "
            f"{esc(', '.join(scenes))} (tolerance ΔE {data['tolerance']})</h2>{how}"
            f"<table><tr><th>reference \\ scene</th>{head}</tr>{matrix}</table>{figs}"
            f"{details}" + (f"<ul>{errors}</ul>" if errors else ""))


def _gain_text(d):
    """How much the image fit lowered the image error, with its standard error."""
    if d.get("kept_brdf_fit"):
        return "the image fit did not lower it: the BRDF fit is kept"
    gain = (f"{num(d.get('image_error_gain'), '.2f')} ± "
            f"{num(d.get('image_error_gain_stderr'), '.2f')} ΔE2000")
    return f"gain {gain}" if d.get("significant", True) else f"no significant gain ({gain})"


def measured(data, out):
    """Ngan et al.'s table: per material the models closest first with their fit errors,
    the median ranks, the errors' chart and, with scenes, the select matrix."""
    err = {(f["reference"], f["model"]): f for f in data.get("fits", [])}
    rows = []
    for ref, order in (data.get("ranks") or {}).items():
        cells = []
        for m in order:
            f = err.get((ref, m)) or {}
            shown = (num(f.get("error"), ".2g") if f.get("converged") else
                     "<span class='error'>not converged</span>")
            images = "".join(f" · {esc(os.path.basename(sc))} ΔE "
                             f"{num(v.get('noise_free'), DE_FMT)}"
                             for sc, v in (f.get("images") or {}).items())
            cells.append(f"{esc(m)} {shown}<small>{images}</small>")
        rows.append(f"<tr><th>{esc(ref)}</th><td>{'<br>'.join(cells)}</td></tr>")
    med = data.get("median_rank") or {}
    ranks = ", ".join(f"{esc(m)} {num(r, 'g')}" for m, r in sorted(med.items(),
                                                                   key=lambda x: x[1]))
    def fastest(c):
        f = c.get("fastest") or {}
        if not f:
            return "–"
        ups = "".join(" · " + esc(u) for u in fastest_notes(c, "×"))
        return (f"<b>{esc(f['model'])}</b><br><small>"
                f"{pm(f.get('seconds'), f.get('seconds_spread'))} s{ups}</small>")

    sel = "".join(f"<tr><th>{esc(c['reference'])}</th><td>{esc(os.path.basename(c['scene']))}"
                  f"</td><td>{esc(c.get('simplest') or 'none')}<br><small>ΔE "
                  f"{num(c.get('simplest_error'), DE_FMT)}</small></td><td>{fastest(c)}</td><td>"
                  f"{esc(c.get('closest') or '-')} (ΔE {num(c.get('closest_error'), DE_FMT)})"
                  f"</td><td>{pm(c.get('reference_seconds'), c.get('reference_seconds_spread'))}"
                  f" s<br><small>{esc(c.get('reference_code_path') or '')}</small></td></tr>"
                  for c in data.get("select", []))
    target = num(data.get("target"), "g")
    select_table = (f"<h3>Simplest and fastest model within ΔE {num(data.get('tolerance'), 'g')}"
                    f"</h3><p class='note'>Fastest: the least time to relMSE {target} (noise "
                    f"constant × seconds per spp, timed per code path and scene), with its "
                    f"speed-ups over the simplest and over the measured table; value ± spread. "
                    f"In a report the timing shares the cores with other jobs, beyond what the "
                    f"spread shows: for cost claims run <code>brdfkit study measured</code> "
                    f"alone.</p><table><tr><th>material</th><th>scene</th><th>simplest</th>"
                    f"<th>fastest (s to relMSE {target})</th><th>closest</th>"
                    f"<th>the table itself</th></tr>{sel}</table>") if sel else ""
    return (f"<h2 id='study-measured'>Study: models fitted to measured materials "
            f"({esc(data.get('metric'))} error)</h2>"
            f"<p class='note'>Every model fitted in BRDF space to each material (its whole "
            f"parameter set, incidences up to {num(data.get('max_theta'), 'g')}°), the "
            f"error relative to the material's own measure; models closest first. Median "
            f"rank over the materials (Ngan et al. 2005): {ranks}.</p>"
            f"<table><tr><th>material</th><th>models, closest first (fit error; image "
            f"ΔE2000 with the noise removed)</th></tr>{''.join(rows)}</table>"
            f"{figures_html(data.get('files'))}{select_table}")


#: ``{study name: fn(data, out) -> HTML section}``
PAGES = {"convergence": convergence, "stability": stability, "fit": fit, "select": select,
         "measured": measured}

"""Every study's section of the report page: ``PAGES = {name: fn(data, out) -> str}``.

``data`` is the study's result as ``results.json`` holds it (the study's ``run`` data
with ``files``, its figures' paths relative to the report folder); ``out`` is the
report folder.  The studies (:mod:`brdfkit.studies`) compute; the report owns every
page, so no study imports :mod:`brdfkit.report`.
"""

from .html import esc, figures_html, num


def convergence(data, out):
    rows = "".join(f"<tr><td>{esc(s['material'])}</td><td>{esc(s['strategy'])}</td>"
                   f"<td class='num'>{num(s['slope'], '.2f')}</td><td class='num'>"
                   f"{num(s['relmse'][-1] if s['relmse'] else None)}</td><td class='num'>"
                   f"{num(s['efficiency'][-1] if s['efficiency'] else None)}</td></tr>"
                   for s in data["series"])
    rows += "".join(f"<tr><td>{esc(e['material'])}</td><td class='error' colspan='4'>error: "
                    f"{esc(e['error'])}</td></tr>" for e in data.get("errors", []))
    fig = figures_html(data.get("files"))
    return (f"<h2 id='study-convergence'>Study: convergence in {esc(data['scene'])}</h2>{fig}"
            f"<table><tr><th>material</th><th>strategy</th><th>log-log slope</th>"
            f"<th>relMSE at max spp</th><th>efficiency</th></tr>{rows}</table>")


def stability(data, out):
    figs = figures_html(data.get("files"))
    bad = [p for p in data["points"] if p["state"] != "ok"]
    rows = "".join(f"<tr><td>{esc(p['model'])}</td><td>{esc(p['variant'])}</td>"
                   f"<td>{esc(p['parameter'])} = {p['value']:g}</td><td>{p['theta_deg']:g}°</td>"
                   f"<td class='FAIL'>{esc(p['state'])}</td></tr>" for p in bad)
    return (f"<h2 id='study-stability'>Study: stability</h2><p>States: ok, variance (relative "
            f"standard error above {data['variance_limit']}), sampling (chi-square, mass, pdf "
            f"or weight test fails), bias (the Monte Carlo albedo from "
            f"{data.get('samples', 4096)} samples disagrees with the quadrature of eval by "
            f"more than 1 %), energy (albedo above 1 by more than 1 %), non-finite.</p>{figs}"
            f"<table><tr><th>model</th><th>variant</th><th>parameter</th><th>θi</th>"
            f"<th>state</th></tr>{rows}</table>")


def _fitted(f):
    """The fitted parameters by name, each with the model's prediction from the
    reference's roughness where it has one (a record from before the registry has
    Phong's three at its top level)."""
    params = f.get("params") or {k: f.get(k) for k in ("exponent", "specular_reflectance",
                                                      "diffuse_reflectance")}
    predicted = f.get("predicted") or ({"exponent": f["walter_mirror_exponent"]}
                                       if f.get("walter_mirror_exponent") else {})
    parts = [f"{esc(k)} {num(v, '.4g')}" + (f" ({num(predicted[k], '.4g')})"
                                           if k in predicted else "")
             for k, v in params.items()]
    tint = " · tinted by the reference's colour" if f.get("tint") else ""
    return "<br>".join(parts) + tint


def fit(data, out):
    rows, models_, predictions = [], [], []
    for f in data["fits"]:
        model = f.get("model", "phong")
        models_.append(model)
        if f.get("prediction"):
            predictions.append(f"{model}: {f['prediction']}")
        head = (f"<tr><td>{esc(f['reference'])}</td><td class='num'>{num(f['alpha'])}</td>"
                f"<td>{esc(model)}</td>")
        if not f.get("converged", True):
            rows.append(f"{head}<td class='FAIL' colspan='3'>not converged: "
                        f"{esc(f.get('not_converged_reason'))}</td></tr>")
            continue
        rows.append(f"{head}<td>{_fitted(f)}</td><td class='num'>{num(f['error'])}</td>"
                    f"<td class='pass'>converged</td></tr>")
    for e in data.get("errors", []):
        rows.append(f"<tr><td>{esc(e['material'])}</td><td></td><td></td><td class='error' "
                    f"colspan='3'>error: {esc(e['error'])}</td></tr>")
    names = ", ".join(dict.fromkeys(models_)) or "empirical models"
    note = (f"<p>In parentheses: the prediction from the reference's roughness "
            f"({esc('; '.join(dict.fromkeys(predictions)))}).</p>") if predictions else ""
    return (f"<h2 id='study-fit'>Study: {esc(names)} fitted to physically based references"
            f"</h2>{figures_html(data.get('files'))}{note}<table><tr><th>reference</th>"
            f"<th>α</th><th>model</th><th>fitted (predicted)</th><th>relative loss</th>"
            f"<th>fit</th></tr>{''.join(rows)}</table>")


def select(data, out):
    rec = data["recommended"]
    pick = f"<p>Recommended: <b>{esc(rec['model'])}</b> (ΔE {rec['error']:.2f}, " \
           f"{rec['seconds'] * 1e3:.1f} ms)</p>" if rec else "<p>No candidate is within the " \
           "tolerance.</p>"
    rows = "".join(f"<tr><td>{esc(r['model'])}</td><td class='num'>{r['error']:.2f}</td>"
                   f"<td class='num'>{r['seconds'] * 1e3:.1f}</td></tr>"
                   for r in data["candidates"])
    fig = figures_html(data.get("files"))
    return (f"<h2 id='study-select'>Study: model selection for {esc(data['reference'])} in "
            f"{esc(data['scene'])} (tolerance ΔE {data['tolerance']})</h2>{pick}{fig}"
            f"<table><tr><th>candidate</th><th>mean ΔE2000</th><th>ms at {data['spp']} spp"
            f"</th></tr>{rows}</table>")


#: ``{study name: fn(data, out) -> HTML section}``
PAGES = {"convergence": convergence, "stability": stability, "fit": fit, "select": select}

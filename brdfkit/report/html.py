"""Stage two of a report: ``index.html`` and its figures, from ``results.json`` alone.

``write_html(out)`` can be called again at any time (``brdfkit report --html-only``)
without rerunning a job.  The page uses no network asset and only relative paths.
"""

import html
import json
import os
from string import Template

from .. import plots
from ..comparison import folder_name
from ..io import atomic_write_text

TEMPLATE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "template.html")
CHECK_ORDER = ("energy", "reciprocity", "sampling", "finite")


def esc(x):
    return html.escape(str(x))


def _first_seed(entry):
    return entry[sorted(entry, key=int)[0]] if entry else None


def _summary_table(doc):
    checks = [c for c in CHECK_ORDER if c in doc["spec"]["checks"]]
    rows = []
    for m in doc["materials"]:
        cells, failed = [], False
        for c in checks:
            recs = m["checks"].get(c, {})
            worst = None
            for seed in sorted(recs, key=int):
                r = recs[seed]
                state = ("pass" if r.get("passed") else "FAIL") if r["status"] == "ok" \
                    else r["status"]
                if worst is None or state != "pass":
                    worst = (state, r.get("summary", r.get("error", "")), seed)
            if worst is None:
                worst = ("not run", "", "")
            failed |= worst[0] != "pass"
            seeds = f" (seed {worst[2]})" if len(recs) > 1 and worst[0] != "pass" else ""
            cells.append(f'<td class="{esc(worst[0])}"><b>{esc(worst[0])}</b>{esc(seeds)}<br>'
                         f'{esc(worst[1])}</td>')
        rows.append((not failed, m["name"],
                     f'<tr><th><a href="#m-{esc(folder_name(m["name"]))}">{esc(m["name"])}'
                     f'</a></th>{"".join(cells)}</tr>'))
    rows.sort(key=lambda r: (r[0], r[1]))       # materials with a failure first
    head = "".join(f"<th>{esc(c)}</th>" for c in checks)
    return f"<table><tr><th>material</th>{head}</tr>{''.join(r[2] for r in rows)}</table>"


def _failures(doc):
    if not doc["failures"]:
        return ""
    items = "".join(f"<h3>{esc(f['label'])}</h3><p>{esc(f['error'])}</p>"
                    f"<pre>{esc(f['traceback'])}</pre>" for f in doc["failures"])
    return f'<h2 id="failures">Failed jobs ({len(doc["failures"])})</h2>{items}'


def figures_html(files):
    """A ``<div class="figs">`` of ``{caption: relative path}`` images ("" when empty)."""
    if not files:
        return ""
    figs = "".join(f'<figure><img src="{esc(p)}" alt="{esc(k)}"></figure>'
                   for k, p in files.items())
    return f'<div class="figs">{figs}</div>'


def _fig(out, rel, fig_ax, caption):
    plots.save(fig_ax[0], os.path.join(out, rel))
    return f'<figure><img src="{esc(rel)}" alt="{esc(caption)}"><figcaption>{esc(caption)}' \
           f'</figcaption></figure>'


def _material_section(doc, m, out):
    slug = folder_name(m["name"])
    figs = []
    if m["profile"]:
        figs.append(_fig(out, f"figures/{slug}-lobes.png",
                         plots.lobe_slices(m["profile"]["slices"], "in-plane f cos θo"),
                         "lobes: in-plane slices"))
    energy = _first_seed(m["checks"].get("energy", {}))
    if energy and energy["status"] == "ok":
        figs.append(_fig(out, f"figures/{slug}-albedo.png",
                         plots.albedo_curve(energy["albedo"], "albedo against θi"),
                         "albedo: quadrature and Monte Carlo"))
    if m["profile"]:
        figs.append(_fig(out, f"figures/{slug}-asymmetry.png",
                         plots.asymmetry_map(m["profile"]["asymmetry"], "reciprocity"),
                         "reciprocity asymmetry map (in-plane)"))
    samp = _first_seed(m["checks"].get("sampling", {}))
    if samp and samp["status"] == "ok" and samp.get("p_values"):
        figs.append(_fig(out, f"figures/{slug}-pvalues.png",
                         plots.p_values(samp["angles"], samp["p_values"],
                                        samp["threshold"]["significance_per_test"],
                                        "chi-square p-values"), "chi-square p-values"))
    renders = _renders_table(doc, m)
    bsdf = esc(json.dumps(m["bsdf"]))
    return (f'<h2 id="m-{esc(slug)}">{esc(m["name"])}</h2><p><code>{bsdf}</code></p>'
            f'<div class="figs">{"".join(figs)}</div>{renders}')


def _renders_table(doc, m):
    if not m["renders"]:
        return ""
    ref = doc["spec"]["render"]["reference"]
    heads, imgs, diffs, mets = [], [], [], []
    for scene, r in m["renders"].items():
        heads.append(f"<th>{esc(scene)}</th>")
        if r["status"] != "ok":
            imgs.append(f'<td class="failed">{esc(r["status"])}: {esc(r.get("error") or "")}</td>')
            diffs.append("<td></td>")
            mets.append("<td></td>")
            continue
        imgs.append(f'<td><img src="{esc(r["png"])}" alt="{esc(m["name"])} in {esc(scene)}">'
                    f'<br>{r["seconds"]:.3f} s (+{r["compile_seconds"]:.2f} s compile)</td>')
        if r.get("difference"):
            diffs.append(f'<td><img src="{esc(r["difference"])}" alt="difference"></td>')
            met = r["metrics"]
            mets.append(f'<td class="num">relMSE {met["relmse"]:.3g}<br>RMSE {met["rmse"]:.3g}'
                        f'<br>ΔE mean {met["delta_e2000_mean"]:.2f}<br>ΔE p95 '
                        f'{met["delta_e2000_p95"]:.2f}<br>FLIP {met["flip"]:.3f}</td>')
        else:
            diffs.append("<td></td>")
            mets.append("<td></td>")
    rows = f"<tr><th></th>{''.join(heads)}</tr><tr><th>render</th>{''.join(imgs)}</tr>"
    if ref:
        rows += (f"<tr><th>difference to {esc(ref['name'])} (ΔE2000)</th>{''.join(diffs)}</tr>"
                 f"<tr><th>metrics</th>{''.join(mets)}</tr>")
    return f'<table class="renders">{rows}</table>'


def _references(doc):
    if not doc["references"]:
        return ""
    cells = "".join(f'<td><img src="{esc(r["png"])}" alt="reference in {esc(s)}"><br>'
                    f'{esc(s)}</td>' if r["status"] == "ok" else
                    f'<td class="failed">{esc(s)}: {esc(r["status"])}</td>'
                    for s, r in doc["references"].items())
    any_ref = next(iter(doc["references"].values()))
    return (f'<h2 id="references">Reference: {esc(any_ref["material"])} at {any_ref["spp"]} spp'
            f'</h2><table class="renders"><tr>{cells}</tr></table>')


def _studies(doc, out):
    from ..studies import STUDY_HTML
    parts = []
    for name, data in doc.get("studies", {}).items():
        if name in STUDY_HTML and data.get("status", "ok") == "ok":
            parts.append(STUDY_HTML[name](data, out))
        else:
            parts.append(f"<h2>Study {esc(name)}</h2><p>{esc(data.get('status'))}</p>")
    return "".join(parts)


def _environment(doc):
    env = doc["environment"]
    rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>"
                   for k, v in env["versions"].items())
    for k in ("variant", "libllvm", "cpu", "cpu_vector_width", "platform", "git_commit",
              "seeds"):
        rows += f"<tr><th>{esc(k)}</th><td>{esc(env[k])}</td></tr>"
    run = doc["run"]
    jobs = run["jobs"]
    rows += (f"<tr><th>run</th><td>{esc(run['created'])}, {run['wall_seconds']:.1f} s, "
             f"{jobs['total']} jobs: {jobs['computed']} computed, {jobs['cached']} cached, "
             f"{jobs['failed']} failed, executor {esc(jobs.get('executor', ''))}</td></tr>")
    return f"<table>{rows}</table><h3>Spec</h3><pre>{esc(doc['spec_text'])}</pre>"


def write_html(out):
    """Render ``out/index.html`` (and ``out/figures/``) from ``out/results.json``."""
    with open(os.path.join(out, "results.json"), encoding="utf-8") as f:
        doc = json.load(f)
    os.makedirs(os.path.join(out, "figures"), exist_ok=True)
    banner = ('<p class="banner">This report is <b>partial</b>: the run was interrupted. '
              'Run the same command again to complete it.</p>') if doc.get("partial") else ""
    spec = doc["spec"]
    intro = (f"{len(doc['materials'])} materials, scenes {esc(', '.join(spec['scenes']))}, "
             f"{spec['render']['spp']} spp at {spec['render']['res']}², variant "
             f"{esc(spec['variant'])}, seeds {esc(spec['seeds'])}; significance "
             f"{spec['tolerances']['significance']} per material.  Data: "
             '<a href="results.json">results.json</a>, <a href="summary.csv">summary.csv</a>, '
             '<a href="albedo.csv">albedo.csv</a>, <a href="renders.csv">renders.csv</a>.')
    with open(TEMPLATE, encoding="utf-8") as f:
        page = Template(f.read()).substitute(
            title=esc(f"brdfkit report: {doc['name']}"), banner=banner, intro=intro,
            summary=_summary_table(doc), failures=_failures(doc),
            materials=_references(doc) + "".join(_material_section(doc, m, out)
                                                 for m in doc["materials"]),
            studies=_studies(doc, out), environment=_environment(doc))
    atomic_write_text(os.path.join(out, "index.html"), page)
    return os.path.join(out, "index.html")

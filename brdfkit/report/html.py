"""Stage two of a report: ``index.html`` and its figures, from ``results.json`` alone.

``write_html(out)`` can be called again at any time (``brdfkit report --html-only``)
without rerunning a job.  The page uses no network asset and only relative paths.

The page always exists: every figure and table takes NaN, inf and missing values
(marked, and counted in the caption), and a section that cannot be drawn at all
is replaced by a box with its error and traceback, so ``index.html`` is written
whatever ``results.json`` holds.
"""

import json
import os
import re
import traceback
from string import Template

from .. import plots
from ..comparison import folder_name
from ..io import atomic_write_text
from ..materials import spec_key
from .markup import DE_FMT, esc, num
from .results import RESULTS, check_result

TEMPLATE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "template.html")
CHECK_ORDER = ("energy", "reciprocity", "sampling", "finite")
#: Summary cells: the CSS class and the words each result shows.
RESULT_TEXT = {"pass": "pass", "warn": "warn", "FAIL": "FAIL", "xfail": "xfail (expected)",
               "skipped": "skipped (not tested)",
               "XPASS": "XPASS (expected to fail)", "error": "error", "not run": "not run"}
ORDER = RESULTS








def _first_seed(entry):
    if not entry:
        return None
    try:
        return entry[sorted(entry, key=int)[0]]
    except (TypeError, ValueError):
        return next(iter(entry.values()))


def _result_of(rec):
    """A check record's result (written by stage one; derived for older results.json)."""
    return rec["result"] if "result" in rec else check_result(rec)


def _slugs(doc):
    """Unique file-name / anchor slugs per material name (distinct even for a
    results.json written before names were checked)."""
    out, used = {}, set()
    for m in doc.get("materials", []):
        base = folder_name(str(m.get("name", "material")))
        slug, k = base, 1
        while slug.lower() in used:
            k += 1
            slug = f"{base}-{k}"
        used.add(slug.lower())
        out[m.get("name")] = slug
    return out


def _counts(doc):
    counts = doc.get("counts")
    if counts is None:
        counts = {}
        for row in doc.get("summary", []):
            counts[row.get("result")] = counts.get(row.get("result"), 0) + 1
    parts = [f'<span class="{esc(r)}">{counts.get(r, 0)} {esc(r)}</span>' for r in
             ("pass", "warn", "FAIL", "xfail", "XPASS", "error", "not run")
             if counts.get(r, 0) or r in ("pass", "warn", "FAIL")]
    return '<p class="counts">Check results: ' + ", ".join(parts) + ".</p>"


def _summary_table(doc, slugs):
    checks = [c for c in CHECK_ORDER if c in doc["spec"].get("checks", CHECK_ORDER)]
    checks += [c for c in doc["spec"].get("checks", []) if c not in checks]
    rows = []
    for m in doc["materials"]:
        cells, results = [], []
        for c in checks:
            recs = m.get("checks", {}).get(c, {})
            worst = None
            for seed in sorted(recs, key=lambda s: int(s) if str(s).isdigit() else 0):
                r = recs[seed]
                state = _result_of(r)
                if worst is None or ORDER.index(state) < ORDER.index(worst[0]):
                    worst = (state, r.get("summary", r.get("error", "")), seed)
            if worst is None:
                worst = ("not run", "", "")
            results.append(worst[0])
            seeds = f" (seed {worst[2]})" if len(recs) > 1 and worst[0] != "pass" else ""
            cells.append(f'<td class="{esc(worst[0].replace(" ", ""))}"><b>{esc(RESULT_TEXT.get(worst[0], worst[0]))}'
                         f'</b>{esc(seeds)}<br>{esc(worst[1])}</td>')
        rank = min((ORDER.index(r) for r in results), default=len(ORDER))
        rows.append((rank, m["name"],
                     f'<tr><th><a href="#m-{esc(slugs[m["name"]])}">{esc(m["name"])}'
                     f'</a></th>{"".join(cells)}</tr>'))
    rows.sort(key=lambda r: (r[0], str(r[1])))       # the worst materials first
    head = "".join(f"<th>{esc(c)}</th>" for c in checks)
    xf = {m["name"]: m.get("expected_failures") for m in doc["materials"]
          if m.get("expected_failures")}
    note = ""
    if xf:
        items = "; ".join(f"{esc(k)}: {esc(', '.join(v))}" for k, v in xf.items())
        note = (f'<p class="note">Expected failures (spec <code>[expected_failures]</code>): '
                f'{items}.  A failure there is <span class="xfail">xfail</span>; a pass is '
                f'<span class="XPASS">XPASS</span> and fails the report.</p>')
    return (_counts(doc) + f"<table><tr><th>material</th>{head}</tr>"
            f"{''.join(r[2] for r in rows)}</table>" + note + _study_failures(doc))


def _study_failures(doc):
    items = doc.get("study_failures") or []
    if not items:
        return ""
    lis = "".join(f"<li>study {esc(f.get('study'))}: {esc(f.get('message'))}</li>"
                  for f in items)
    return f'<p class="FAIL">Studies that found a failure:</p><ul>{lis}</ul>'


def _failures(doc):
    if not doc.get("failures"):
        return ""
    items = "".join(f"<h3>{esc(f.get('label'))}</h3><p>{esc(f.get('error'))}</p>"
                    f"<pre>{esc(f.get('traceback'))}</pre>" for f in doc["failures"])
    return (f'<h2 id="failures">Failed jobs ({len(doc["failures"])}): errors</h2>'
            f'<p class="error">These jobs could not run (an error, not a check result); '
            f'the next run runs them again.</p>{items}')





def error_box(what, exc=None, message=None, tb=None):
    """A visible box saying that ``what`` could not be drawn, with the traceback: of the
    exception being handled (``exc``), or as given (``message``, ``tb``)."""
    if exc is not None:
        tb, message = traceback.format_exc(), f"{type(exc).__name__}: {exc}"
    return (f'<div class="drawerror"><b>{esc(what)} could not be drawn</b>: '
            f'{esc(message or "")}<pre>{esc(tb or "")}</pre></div>')


class _Figures:
    """Draws figures into ``out/figures`` and remembers which files it wrote.

    A call records the figure and returns a placeholder; :meth:`draw` then draws every
    recorded figure, in a few processes when there are many (each figure is a
    matplotlib drawing from the results, independent of the others), and
    :meth:`fill` puts each figure's HTML (or its error box) in its placeholder."""

    #: Below this many figures they are drawn here, without starting processes.
    PARALLEL_FROM = 12

    def __init__(self, out):
        self.out, self.written, self.tasks = out, set(), []

    def __call__(self, rel, make, caption):
        self.tasks.append((rel, make, caption))
        return f"\x00figure {len(self.tasks) - 1}\x00"

    def draw(self):
        """Draw every recorded figure; returns {index: HTML}."""
        n = len(self.tasks)
        outcomes = None
        if n >= self.PARALLEL_FROM and (os.cpu_count() or 1) > 1:
            outcomes = _draw_in_processes(self.tasks, self.out)
        if outcomes is None:
            outcomes = [_draw_one(self.tasks, self.out, i) for i in range(n)]
        html = {}
        for i, (count, error, tb) in enumerate(outcomes):
            rel, _, caption = self.tasks[i]
            if error is not None:
                html[i] = f"<figure>{error_box(caption, message=error, tb=tb)}</figure>"
                continue
            self.written.add(os.path.normpath(rel))
            mark = (f'<br><span class="nonfinite">{count} NaN/inf/missing values (marked)'
                    f'</span>' if count else "")
            html[i] = (f'<figure><img src="{esc(rel)}" alt="{esc(caption)}"><figcaption>'
                       f'{esc(caption)}{mark}</figcaption></figure>')
        return html

    def fill(self, text, html):
        return re.sub("\x00figure (\\d+)\x00", lambda m: html[int(m.group(1))], text)

    def remove_stale(self):
        """Delete the figures an earlier run wrote (by the folder's mark,
        :mod:`.folder`) that this rendering did not (removed materials), never a file
        brdfkit did not write; then record this rendering's figures in the mark."""
        from .folder import write_mark, written_figures
        folder = os.path.join(self.out, "figures")
        for rel in sorted(written_figures(self.out) - self.written):
            path = os.path.join(self.out, rel)
            if os.path.dirname(path) == folder and os.path.isfile(path):
                try:
                    os.unlink(path)
                except OSError:
                    pass
        write_mark(self.out, self.written)


_TASKS = None                  # the figures a forked drawing process inherits


def _draw_one(tasks, out, i):
    """Draw figure ``i`` of ``tasks``: (non-finite count, error or None, traceback)."""
    rel, make, _ = tasks[i]
    try:
        fig, _ = make()
        count = getattr(fig, "nonfinite", 0)
        plots.save(fig, os.path.join(out, rel))
        return count, None, ""
    except Exception as exc:
        return 0, f"{type(exc).__name__}: {exc}", traceback.format_exc()


def _draw_forked(args):
    out, i = args
    return _draw_one(_TASKS, out, i)


def _draw_in_processes(tasks, out):
    """Every figure drawn by two forked processes (they inherit the figures' data and
    drawing functions), or None where that cannot be done here; the caller then draws
    them itself.  The children draw with matplotlib only; should one never finish (a
    lock another thread of this process held when it forked), the pool is ended after a
    generous time and the figures are drawn here instead, so the page is never lost."""
    import multiprocessing
    global _TASKS
    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError:
        return None
    _TASKS = tasks
    try:
        with ctx.Pool(min(2, os.cpu_count() or 1)) as pool:
            pending = pool.map_async(_draw_forked, [(out, i) for i in range(len(tasks))],
                                     chunksize=2)
            return pending.get(timeout=60 + 5 * len(tasks))
    except (OSError, multiprocessing.TimeoutError):
        return None
    finally:
        _TASKS = None


def _material_section(doc, m, slug, fig):
    figs = []
    prof = m.get("profile")
    if prof:
        figs.append(fig(f"figures/{slug}-lobes.png",
                        lambda: plots.lobe_slices(prof.get("slices") or {}, "in-plane f cos θo"),
                        "lobes: in-plane slices"))
    energy = _first_seed(m.get("checks", {}).get("energy", {}))
    if energy and energy.get("status") == "ok":
        figs.append(fig(f"figures/{slug}-albedo.png",
                        lambda: plots.albedo_curve(energy.get("albedo"), "albedo against θi"),
                        "albedo: quadrature and Monte Carlo"))
    if prof:
        figs.append(fig(f"figures/{slug}-asymmetry.png",
                        lambda: plots.asymmetry_map(prof.get("asymmetry") or {}, "reciprocity"),
                        "reciprocity asymmetry map (in-plane)"))
    samp = _first_seed(m.get("checks", {}).get("sampling", {}))
    if samp and samp.get("status") == "ok" and "p_values" in samp:
        thr = samp.get("threshold")
        level = thr.get("significance_per_test") if isinstance(thr, dict) else None
        figs.append(fig(f"figures/{slug}-pvalues.png",
                        lambda: plots.p_values(samp.get("angles") or [], samp.get("p_values"),
                                               level, "chi-square p-values"),
                        "chi-square p-values"))
    renders = _guard("renders of " + str(m["name"]), lambda: _renders_table(doc, m))
    renders = _guard("pairing of " + str(m["name"]), lambda: _pairing(doc, m)) + renders
    bsdf = esc(json.dumps(m.get("bsdf"), default=str))
    result = m.get("result")
    badge = (f' <span class="{esc(result)}">{esc(RESULT_TEXT.get(result, result))}</span>'
             if result else "")
    return (f'<h2 id="m-{esc(slug)}">{esc(m["name"])}{badge}</h2><p><code>{bsdf}</code></p>'
            f'<div class="figs">{"".join(figs)}</div>{renders}')


def _renders_table(doc, m):
    if not m.get("renders"):
        return ""
    ref = _reference_name(doc, m)
    heads, imgs, diffs, mets = [], [], [], []
    for scene, r in m["renders"].items():
        heads.append(f"<th>{esc(scene)}</th>")
        if r.get("status") != "ok":
            imgs.append(f'<td class="error">{esc(r.get("status"))}: '
                        f'{esc(r.get("error") or "")}</td>')
            diffs.append("<td></td>")
            mets.append("<td></td>")
            continue
        bad = r.get("non_finite_pixels") or 0
        badtxt = (f'<br><span class="nonfinite">{bad} NaN/inf pixels (magenta)</span>'
                  if bad else "")
        imgs.append(f'<td><img src="{esc(r.get("png"))}" alt="{esc(m["name"])} in {esc(scene)}">'
                    f'<br>{num(r.get("seconds"), ".3f")} s (+{num(r.get("compile_seconds"), ".2f")}'
                    f' s compile){badtxt}</td>')
        if r.get("difference"):
            diffs.append(f'<td><img src="{esc(r["difference"])}" alt="difference"></td>')
            met = r.get("metrics") or {}
            dn = met.get("denoised") if isinstance(met.get("denoised"), dict) else {}
            clean = (f'<br><b>noise-free</b>: ΔE {num(dn.get("delta_e2000_mean"), DE_FMT)}, '
                     f'relMSE {num(dn.get("relmse"), ".2g")}<br>noise floor ΔE '
                     f'{num(dn.get("delta_e2000_noise"), DE_FMT)}' if dn else "")
            mets.append(f'<td class="num">relMSE {num(met.get("relmse"))}<br>RMSE '
                        f'{num(met.get("rmse"))}<br>ΔE mean {num(met.get("delta_e2000_mean"), ".2f")}'
                        f'<br>ΔE p95 {num(met.get("delta_e2000_p95"), ".2f")}'
                        + (f'<br>FLIP {num(met.get("flip"), ".3f")}' if "flip" in met else "")
                        + f'{clean}</td>')
        else:
            diffs.append("<td></td>")
            mets.append("<td></td>")
    rows = f"<tr><th></th>{''.join(heads)}</tr><tr><th>render</th>{''.join(imgs)}</tr>"
    if ref:
        rows += (f"<tr><th>difference to {esc(ref)}{delta_e_legend()}</th>{''.join(diffs)}"
                 f"</tr><tr><th>metrics</th>{''.join(mets)}</tr>")
    return f'<table class="renders">{rows}</table>'


def delta_e_legend():
    """The one legend of every difference map: ΔE2000 on the fixed scale of
    :func:`brdfkit.plots.difference_image`, grey where the material is not seen."""
    top = plots.DELTA_E_SCALE
    return (f'<div class="scale"><span class="bar" style="background: {plots.scale_css()}">'
            f'</span><span class="ticks"><span>0</span><span>{top / 2:g}</span>'
            f'<span>≥ {top:g}</span></span><small>ΔE2000, one scale for every map; '
            f'<span class="outside">grey</span>: not the material</small></div>')


def _reference_name(doc, m):
    """The name of the material ``m`` is compared with, or None.  A results.json
    from before pairs has no ``reference`` per material: every render was compared
    with the spec's one ``[render] reference``."""
    if "reference" in m:
        return m.get("reference")
    ref = (doc.get("spec") or {}).get("render", {}).get("reference")
    return ref.get("name") if isinstance(ref, dict) else None


def _reference_of(doc, m):
    """The names of the materials that name ``m`` as their reference."""
    if "reference_of" in m:
        return list(m.get("reference_of") or [])
    return _compared_with(doc, m.get("name"))


def _compared_with(doc, name):
    """The names of the materials compared with the material called ``name`` (for a
    results.json from before pairs, which does not list them)."""
    return [o.get("name") for o in doc.get("materials", [])
            if isinstance(o, dict) and _reference_name(doc, o) == name]


def _link(doc, name):
    """``name``, linked to its material section when it is one of the report's."""
    slug = _slugs(doc).get(name)
    return f'<a href="#m-{esc(slug)}">{esc(name)}</a>' if slug else esc(name)


def _pairing(doc, m):
    """What ``m`` is compared with, and whose reference it is."""
    ref = _reference_name(doc, m)
    of = _reference_of(doc, m)
    others = [n for n in of if n != m.get("name")]
    parts = []
    if ref:
        parts.append(f"compared with {_link(doc, ref)}")
    if others:
        parts.append("this is the reference of: " +
                     ", ".join(_link(doc, n) for n in others))
    if not parts:
        parts.append("this is its own reference (not compared)" if of else "no reference")
    return f'<p class="pairing">{"; ".join(parts)}.</p>'


def _reference_records(doc):
    """``references`` as a list of records (a dict keyed by scene before pairs)."""
    refs = doc.get("references") or []
    if isinstance(refs, dict):
        return [{"scene": s, **r} for s, r in refs.items() if isinstance(r, dict)]
    return [r for r in refs if isinstance(r, dict)]


def _references(doc):
    recs = _reference_records(doc)
    if not recs:
        return ""
    scenes = list(dict.fromkeys(str(r.get("scene")) for r in recs))
    rows = {}                        # (name, BSDF) -> {scene: record}: a row per reference
    for r in recs:
        key = (str(r.get("material")), spec_key(r.get("bsdf")))
        rows.setdefault(key, {})[str(r.get("scene"))] = r
    body = []
    for (name, _), by_scene in rows.items():
        first = next(iter(by_scene.values()))
        of = first.get("reference_of")
        if of is None:
            of = _compared_with(doc, name)
        note = (f'<br><small>reference of: {", ".join(_link(doc, n) for n in of)}</small>'
                if of else "")
        cells = []
        for s in scenes:
            r = by_scene.get(s)
            if r is None:
                cells.append("<td></td>")
            elif r.get("status") == "ok":
                cells.append(f'<td><img src="{esc(r.get("png"))}" alt="{esc(name)} in '
                             f'{esc(s)}"></td>')
            else:
                cells.append(f'<td class="error">{esc(r.get("status"))}</td>')
        body.append(f"<tr><th>{_link(doc, name)}{note}</th>{''.join(cells)}</tr>")
    spp = ", ".join(dict.fromkeys(str(r.get("spp")) for r in recs))
    title = (f"Reference: {esc(next(iter(rows))[0])}" if len(rows) == 1 else
             f"References ({len(rows)})")
    head = "".join(f"<th>{esc(s)}</th>" for s in scenes)
    return (f'<h2 id="references">{title} at {esc(spp)} spp</h2><table class="renders">'
            f'<tr><th>reference</th>{head}</tr>{"".join(body)}</table>')





def _de_cell(r):
    """A pairs-table cell: the render's noise-free mean ΔE2000, ``*`` where it lies
    below the noise floor (raw value and floor in its title)."""
    if not isinstance(r, dict):
        return f'<td class="num">{num(None)}</td>'
    if r.get("status") != "ok":
        return f'<td class="error">{esc(r.get("status"))}</td>'
    met = r.get("metrics") or {}
    dn = met.get("denoised")
    if not isinstance(dn, dict):
        return f'<td class="num">{num(met.get("delta_e2000_mean"), DE_FMT)}</td>'
    de, floor = dn.get("delta_e2000_mean"), dn.get("delta_e2000_noise")
    low = all(isinstance(x, (int, float)) and not isinstance(x, bool)
              for x in (de, floor)) and de < floor
    return (f'<td class="num{" withinnoise" if low else ""}" title="raw '
            f'{num(met.get("delta_e2000_mean"), DE_FMT)}, noise floor {num(floor, DE_FMT)}">'
            f'{num(de, DE_FMT)}{"*" if low else ""}</td>')


def fitted_params(fit, bsdf=None):
    """The fitted parameters of a pair, in words: each value to 3 significant digits (a
    colour as the RGB the fitted ``bsdf`` carries, the reference's tint applied), and
    what is wrong with the fit if anything is."""
    if not isinstance(fit, dict):
        return num(None)
    params = fit.get("params") or {}
    short = {"exponent": "n", "specular_reflectance": "ks", "diffuse_reflectance": "kd",
             "reflectance": "R"}
    parts = []
    for k, v in params.items():
        rgb = (bsdf or {}).get(k) if isinstance(bsdf, dict) else None
        if isinstance(rgb, dict) and isinstance(rgb.get("value"), list):
            v = "(" + ", ".join(num(c, ".3f") for c in rgb["value"]) + ")"
        else:
            v = num(v)
        parts.append(f"{short.get(k, k)} {v}")
    text = ", ".join(parts)
    notes = []
    if fit.get("at_bound"):
        notes.append(f"at its bound: {esc(', '.join(map(str, fit['at_bound'])))}")
    if fit.get("converged") is False:
        notes.append(f"not converged: {esc(fit.get('not_converged_reason'))}")
    return text + (f'<br><span class="warn">{"; ".join(notes)}</span>' if notes else "")


def _pair_slug(name):
    return "p-" + folder_name(str(name))


def _pairs(doc):
    """The pairs table: each fitted pair (``[pairs]``) and each declared comparison
    (``[references]``), with the noise-free mean ΔE2000 per scene."""
    fitted = [p for p in doc.get("pairs") or [] if isinstance(p, dict)]
    declared = [m for m in doc.get("materials", []) if isinstance(m, dict) and
                _reference_name(doc, m)]
    if not fitted and not declared:
        return ""
    scenes = [str(s) for s in (doc.get("spec") or {}).get("scenes") or []]
    for m in fitted + declared:
        scenes += [s for s in (m.get("renders") or {}) if s not in scenes]
    rows = []
    for p in fitted:
        if p.get("status") != "ok":
            cells = f'<td class="error" colspan="{len(scenes) + 1}">fit {esc(p.get("status"))}'
            cells += f': {esc(p.get("error") or "")}</td>'
        else:
            cells = f'<td>{fitted_params(p.get("fit"), p.get("bsdf"))}</td>' + "".join(
                _de_cell((p.get("renders") or {}).get(s)) for s in scenes)
        rows.append(f'<tr><th><a href="#{esc(_pair_slug(p.get("name")))}">'
                    f'{esc(p.get("model"))}</a></th><td>{_link(doc, p.get("reference"))}</td>'
                    f'{cells}</tr>')
    for m in declared:
        rows.append(f"<tr><th>{_link(doc, m.get('name'))}</th>"
                    f"<td>{_link(doc, _reference_name(doc, m))}</td><td>declared in "
                    "<code>[references]</code> (not fitted)</td>" +
                    "".join(_de_cell((m.get("renders") or {}).get(s)) for s in scenes) +
                    "</tr>")
    head = "".join(f"<th>{esc(s)}</th>" for s in scenes)
    return ('<h2 id="pairs">Pairs: each model fitted to each reference</h2>'
            '<p class="note">Each model is fitted to the reference in BRDF space (its '
            'parameters minimise the cos-weighted L2 distance of f cos θo over incidences '
            'up to <code>[pairs] max_theta</code>; ks and kd share an energy budget), then '
            'rendered and compared with the reference\'s converged render. Values: mean '
            'CIEDE2000 colour difference (ΔE2000) over the pixels where the material is '
            'seen (not the background both share), with the noise of both renders removed, '
            'to 0.1 (what the noise removal is tested to); <code>*</code>: below the noise '
            'floor (what two renders of one BSDF at these sample counts differ by), not a '
            'difference the renders resolve. 0 is identical; the select study\'s default '
            'tolerance is 2.</p>'
            f'<table><tr><th>model</th><th>reference</th><th>fitted parameters</th>{head}'
            f'</tr>{"".join(rows)}</table>')


def _pair_sections(doc):
    """Each fitted pair's renders and difference maps."""
    out = []
    for p in doc.get("pairs") or []:
        if not isinstance(p, dict) or not p.get("renders"):
            continue
        bsdf = esc(json.dumps(p.get("bsdf"), default=str))
        out.append(f'<h3 id="{esc(_pair_slug(p.get("name")))}">{esc(p.get("name"))}'
                   f'</h3><p>{fitted_params(p.get("fit"), p.get("bsdf"))}<br>'
                   f'<code>{bsdf}</code></p>' +
                   _guard("renders of " + str(p.get("name")), lambda p=p: _renders_table(doc, p)))
    if not out:
        return ""
    return '<h2 id="pair-renders">Fitted pairs: renders and differences</h2>' + "".join(out)


def _studies(doc, out):
    from .study_pages import PAGES
    parts = []
    for name, data in doc.get("studies", {}).items():
        if name in PAGES and data.get("status", "ok") == "ok":
            parts.append(_guard(f"study {name}", lambda: PAGES[name](data, out)))
        else:
            parts.append(f"<h2>Study {esc(name)}</h2><p class='error'>"
                         f"{esc(data.get('status'))} (see the errors above)</p>")
    return "".join(parts)


def _environment(doc):
    env = doc.get("environment", {})
    rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>"
                   for k, v in env.get("versions", {}).items())
    for k in ("variant", "libllvm", "cpu", "cpu_vector_width", "platform", "git_commit",
              "seeds"):
        rows += f"<tr><th>{esc(k)}</th><td>{esc(env.get(k))}</td></tr>"
    run = doc.get("run", {})
    jobs = run.get("jobs", {})
    rows += (f"<tr><th>run</th><td>{esc(run.get('created'))}, "
             f"{num(run.get('wall_seconds'), '.1f')} s, "
             f"{esc(jobs.get('total'))} jobs: {esc(jobs.get('computed'))} computed, "
             f"{esc(jobs.get('cached'))} cached, {esc(jobs.get('failed'))} failed, executor "
             f"{esc(jobs.get('executor', ''))}</td></tr>")
    return f"<table>{rows}</table><h3>Spec</h3><pre>{esc(doc.get('spec_text', ''))}</pre>"


def _guard(what, make):
    try:
        return make()
    except Exception as exc:
        return error_box(what, exc)


def _intro(doc):
    spec = doc["spec"]
    r = spec.get("render", {})
    return (f"{len(doc['materials'])} materials, scenes {esc(', '.join(spec.get('scenes', [])))}, "
            f"{esc(r.get('spp'))} spp at {esc(r.get('res'))}², variant "
            f"{esc(spec.get('variant'))}, seeds {esc(spec.get('seeds'))}; significance "
            f"{esc(spec.get('tolerances', {}).get('significance'))} per material.  Data: "
            '<a href="results.json">results.json</a>, <a href="summary.csv">summary.csv</a>, '
            '<a href="albedo.csv">albedo.csv</a>, <a href="renders.csv">renders.csv</a>.')


def write_html(out):
    """Render ``out/index.html`` (and ``out/figures/``) from ``out/results.json``.

    Raises ``OSError`` / ``ValueError`` only when ``results.json`` cannot be read;
    whatever it holds, a page is written."""
    with open(os.path.join(out, "results.json"), encoding="utf-8") as f:
        doc = json.load(f)
    if not isinstance(doc, dict):
        raise ValueError(f"{os.path.join(out, 'results.json')} is not a results document")
    os.makedirs(os.path.join(out, "figures"), exist_ok=True)
    fig = _Figures(out)
    banner = ('<p class="banner">This report is <b>partial</b>: the run was interrupted. '
              'Run the same command again to complete it.</p>') if doc.get("partial") else ""
    slugs = _guard("material names", lambda: _slugs(doc))
    if not isinstance(slugs, dict):
        slugs = {}
    materials = doc.get("materials", [])
    sections = "".join(_guard(f"material {m.get('name')}",
                              lambda m=m: _material_section(doc, m, slugs.get(
                                  m.get("name"), "material"), fig))
                       for m in materials)
    with open(TEMPLATE, encoding="utf-8") as f:
        page = Template(f.read()).substitute(
            title=esc(f"brdfkit report: {doc.get('name', '')}"), banner=banner,
            intro=_guard("introduction", lambda: _intro(doc)),
            summary=_guard("summary", lambda: _summary_table(doc, slugs)),
            failures=_guard("errors", lambda: _failures(doc)),
            materials=_guard("pairs", lambda: _pairs(doc)) +
            _guard("references", lambda: _references(doc)) +
            _guard("fitted pairs", lambda: _pair_sections(doc)) + sections,
            studies=_guard("studies", lambda: _studies(doc, out)),
            environment=_guard("environment", lambda: _environment(doc)))
    page = fig.fill(page, fig.draw())
    atomic_write_text(os.path.join(out, "index.html"), page)
    fig.remove_stale()
    return os.path.join(out, "index.html")

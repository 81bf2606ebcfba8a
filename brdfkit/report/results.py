"""Stage one of a report: ``results.json`` and CSV tables from the job results.

Every path in ``results.json`` is relative to the report folder.  Fields that
vary from run to run (timings, the date, cache counts) are the ``run`` block and
the keys in :data:`VOLATILE`; everything else is identical for identical specs
and seeds, whichever executor ran the jobs.

Pairs (spec ``[references]``): each material record has ``reference`` (the name
of the material its renders are compared with, or null) and ``reference_of``
(the materials that name it as their reference); ``references`` is a list of one
record per reference and scene: ``{"material", "bsdf", "scene", "spp",
"reference_of", "status", "exr", "png", "render"}``.  (Before pairs it was a dict
keyed by scene, for one reference; the page still reads that.)
"""

import csv
import datetime
import io
import os
import platform
import subprocess

from ..io import atomic_write_json, atomic_write_text
from ..materials import spec_key
from ..studies.fit_brdf import fitted_name
from .spec import reference_of

VOLATILE = {"seconds", "compile_seconds", "samples_per_second", "run"}


def environment(spec):
    from .. import libllvm
    from ..doctor import versions
    env = {"versions": versions(), "variant": spec["variant"], "seeds": spec["seeds"],
           "libllvm": os.environ.get(libllvm.ENV_VAR) or _try(libllvm.find_libllvm),
           "cpu": libllvm.cpu_name(), "cpu_vector_width": libllvm.cpu_vector_width(),
           "platform": platform.platform(), "git_commit": _git_commit()}
    return env


def _try(fn):
    try:
        return fn()
    except Exception as exc:
        return f"unavailable ({exc})"


def _git_commit():
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                           text=True, timeout=10)
        if r.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain"], cwd=here,
                                   capture_output=True, text=True, timeout=10).stdout.strip()
            return r.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return "unknown"


def _spec_json(spec):
    out = {k: v for k, v in spec.items() if k not in ("materials", "render", "text")}
    out["materials"] = [{"name": m.name, "bsdf": m.spec} for m in spec["materials"]]
    out["plugins"] = [{k: v for k, v in p.items() if k != "source"}
                      for p in spec.get("plugins", [])]
    r = dict(spec["render"])
    r["reference"] = None if r["reference"] is None else {"name": r["reference"].name,
                                                         "bsdf": r["reference"].spec}
    out["render"] = r
    out["references"] = {name: None if ref is None else {"name": ref.name, "bsdf": ref.spec}
                         for name, ref in (spec.get("references") or {}).items()}
    if "pairs" in spec:
        out["pairs"] = {**spec["pairs"], "references": [
            {"name": m.name, "bsdf": m.spec} for m in spec["pairs"]["references"]]}
    return out


#: What a check's summary cell says: its verdict, or, for an expected failure
#: (``expected_failures`` in the spec), ``xfail`` when it failed as expected and
#: ``XPASS`` when it did not; ``error`` when its job could not run; ``skipped`` when
#: the law could not be tested (e.g. sampling of delta components only), never a pass.
RESULTS = ("error", "FAIL", "XPASS", "not run", "warn", "xfail", "skipped", "pass")
#: Results that make the report's outcome a failure (exit 1).
FAILING = ("FAIL", "XPASS")


def check_result(rec, expected=False):
    """The summary result of one check record (see :data:`RESULTS`)."""
    if rec.get("status") == "not run":
        return "not run"
    if rec.get("status") != "ok":
        return "error"
    verdict = rec.get("verdict") or ("pass" if rec.get("passed") else "fail")
    if verdict == "skipped":
        return "skipped"
    if expected:
        return "xfail" if verdict == "fail" else "XPASS"
    return {"pass": "pass", "warn": "warn"}.get(verdict, "FAIL")


def worst_result(results):
    """The worst of several results, in the order of :data:`RESULTS`."""
    return min(results, key=RESULTS.index, default="not run")


def outcome(doc):
    """``"error"`` (a job could not run), ``"fail"`` (a check failed, an expected
    failure passed, or a study found a failure), else ``"ok"`` (warnings allowed)."""
    if doc["failures"]:
        return "error"
    counts = doc["counts"]
    if any(counts.get(r) for r in FAILING) or doc["study_failures"]:
        return "fail"
    return "ok"


def assemble(spec, job_list, results):
    """The results document (without the ``run`` block)."""
    by_kind = {}
    for job in job_list:
        by_kind.setdefault(job["kind"], []).append((job, results.get(job["hash"])))
    expected = spec.get("expected_failures", {})
    materials = {m.name: {"name": m.name, "bsdf": m.spec, "checks": {}, "profile": None,
                          "renders": {}, "expected_failures": expected.get(m.name, [])}
                 for m in spec["materials"]}
    # "reference": the material compared with (None: no comparison, or itself);
    # "reference_of": the materials whose [references] / [render] reference names it.
    configured = spec.get("references") or {m.name: spec["render"].get("reference")
                                            for m in spec["materials"]}
    for m in spec["materials"]:
        ref = reference_of(spec, m)
        materials[m.name]["reference"] = None if ref is None else ref.name
        materials[m.name]["reference_of"] = [n for n, r in configured.items()
                                             if r is not None and r.name == m.name]
    failures, summary = [], []
    for job, res in (pair for pairs in by_kind.values() for pair in pairs):
        if res is None:
            continue
        if res["status"] != "ok":
            failures.append({"label": job["label"], "kind": job["kind"], "hash": job["hash"],
                             "error": res["error"], "traceback": res["traceback"]})
    for job, res in by_kind.get("check", []):
        p = job["params"]
        name = p["material"]["name"]
        entry = materials[name]["checks"].setdefault(p["check"], {})
        if res is None:
            rec = {"status": "not run"}
        elif res["status"] != "ok":
            rec = {"status": "failed", "error": res["error"]}
        else:
            rec = {"status": "ok", **res["data"]}
        xf = p["check"] in expected.get(name, ())
        rec["expected_failure"] = xf
        rec["result"] = check_result(rec, xf)
        entry[str(p["seed"])] = rec
        summary.append({"material": name, "check": p["check"], "seed": p["seed"],
                        "result": rec["result"], "verdict": rec.get("verdict"),
                        "expected_failure": xf,
                        "key_figure": rec.get("summary", rec.get("error", ""))})
    for m in materials.values():
        m["result"] = worst_result([r["result"] for recs in m["checks"].values()
                                    for r in recs.values()]) if m["checks"] else "not run"
    for job, res in by_kind.get("profile", []):
        if res is not None and res["status"] == "ok":
            materials[job["params"]["material"]["name"]]["profile"] = res["data"]
    # One record per reference and scene; "reference_of": the materials compared with it.
    compared = {}                          # BSDF key -> names of the materials compared
    for m in spec["materials"]:
        ref = reference_of(spec, m)
        if ref is not None:
            compared.setdefault(ref.key, []).append(m.name)
    pairs_spec = spec.get("pairs") or {}
    for ref in pairs_spec.get("references", []) if pairs_spec.get("models") else ():
        compared.setdefault(ref.key, []).extend(fitted_name(model, ref.name)
                                                for model in pairs_spec["models"])
    references = []
    for job, res in by_kind.get("reference", []):
        mp = job["params"]["material"]
        references.append({"material": mp["name"], "bsdf": mp["spec"],
                           "scene": job["params"]["scene"]["scene"],
                           "spp": job["params"]["spp"],
                           "reference_of": compared.get(spec_key(mp["spec"]), []),
                           "status": "not run" if res is None else res["status"],
                           **(res["files"] if res is not None and res["status"] == "ok"
                              else {})})
    for job, res in by_kind.get("render", []):
        p = job["params"]
        scene = p["scene"]["scene"]
        materials[p["material"]["name"]]["renders"][scene] = _render_record(res)
    pairs = _fitted_pairs(by_kind)
    studies, study_failures = {}, []
    for job, res in by_kind.get("study", []):
        name = job["params"]["study"]
        if res and res["status"] == "ok":
            studies[name] = {**res["data"], "files": res["files"]}
            for msg in res["data"].get("failures", []) or []:
                study_failures.append({"study": name, "message": msg})
            for err in res["data"].get("errors", []) or []:      # a material failed alone
                failures.append({"label": f"study {name}: {err.get('material')}",
                                 "kind": "study", "hash": job["hash"],
                                 "error": err.get("error", ""),
                                 "traceback": err.get("traceback", "")})
        else:
            studies[name] = {"status": "not run" if res is None else "failed"}
    summary.sort(key=lambda r: (RESULTS.index(r["result"]) if r["result"] in RESULTS else 99,
                                r["material"], r["check"], r["seed"]))
    counts = {r: 0 for r in RESULTS}
    for row in summary:
        counts[row["result"]] = counts.get(row["result"], 0) + 1
    doc = {"name": spec["name"], "spec": _spec_json(spec), "spec_text": spec["text"],
           "environment": environment(spec), "summary": summary, "counts": counts,
           "materials": list(materials.values()), "references": references,
           "pairs": pairs,
           "studies": studies, "study_failures": study_failures, "failures": failures}
    doc["outcome"] = outcome(doc)
    return doc


def _render_record(res):
    """A render's record in ``renders`` (its files and data, or why there is none)."""
    if res is None or res["status"] != "ok":
        return {"status": "not run" if res is None else "failed",
                "error": None if res is None else res["error"]}
    return {"status": "ok", **res["files"], **{k: v for k, v in res["data"].items()
                                               if k not in ("material", "scene")}}


#: What a fitted pair keeps of its fit record.
FIT_KEYS = ("params", "tint", "converged", "not_converged_reason", "at_bound", "error",
            "iterations", "max_theta")


def _fitted_pairs(by_kind):
    """``[pairs]``: one record per model and reference, in plan order: ``name``,
    ``model``, ``reference``, ``bsdf`` (the fitted material), ``fit`` (its parameters,
    convergence, bounds) and ``renders`` per scene, compared with the reference."""
    out = {}
    for job, res in by_kind.get("fit", []):
        p = job["params"]
        rec = {"name": fitted_name(p["model"], p["reference"]["name"]), "model": p["model"],
               "reference": p["reference"]["name"],
               "bsdf": None, "fit": None, "renders": {}, "status": "not run"}
        if res is not None:
            rec["status"] = res["status"]
            if res["status"] == "ok":
                rec["bsdf"] = res["data"].get("fitted_bsdf")
                rec["fit"] = {k: res["data"].get(k) for k in FIT_KEYS}
            else:
                rec["error"] = res["error"]
        out[job["hash"]] = rec
    for job, res in by_kind.get("pair", []):
        rec = out.get(job["deps"][1])
        if rec is not None:
            rec["renders"][job["params"]["scene"]["scene"]] = _render_record(res)
    return list(out.values())


def _csv(rows, header):
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def write_csvs(doc, out):
    atomic_write_text(os.path.join(out, "summary.csv"), _csv(
        [(r["material"], r["check"], r["seed"], r["result"], r["key_figure"])
         for r in doc["summary"]], ["material", "check", "seed", "result", "key_figure"]))
    rows = []
    for m in doc["materials"]:
        for seed, rec in m["checks"].get("energy", {}).items():
            for a in rec.get("albedo", []):
                rows.append((m["name"], seed, a["theta_deg"], a["quadrature"], a["monte_carlo"],
                             a["stderr"], a["quadrature_error"]))
    atomic_write_text(os.path.join(out, "albedo.csv"), _csv(rows, [
        "material", "seed", "theta_deg", "quadrature", "monte_carlo", "stderr",
        "quadrature_error"]))
    rows = []
    keys = ("relmse", "rmse", "delta_e2000_mean", "delta_e2000_p95", "flip")
    #: metrics["denoised"] key -> CSV column
    clean = {"relmse": "relmse_noise_free", "delta_e2000_mean": "delta_e2000_mean_noise_free",
             "delta_e2000_noise": "delta_e2000_noise"}
    for m in doc["materials"] + doc["pairs"]:
        for scene, r in m["renders"].items():
            if r["status"] == "ok":
                met = r.get("metrics") or {}
                dn = met.get("denoised") if isinstance(met.get("denoised"), dict) else {}
                rows.append((m["name"], scene, m.get("reference") or "",
                             *[met.get(k) for k in keys], *[dn.get(k) for k in clean],
                             r["seconds"], r["compile_seconds"]))
    atomic_write_text(os.path.join(out, "renders.csv"), _csv(
        rows, ["material", "scene", "reference", *keys,
               *clean.values(),
               "seconds", "compile_seconds"]))


def write_results(spec, job_list, results, stats, out, wall, partial=False):
    doc = assemble(spec, job_list, results)
    doc["partial"] = partial
    doc["run"] = {"created": datetime.datetime.now(datetime.timezone.utc).isoformat(
        timespec="seconds"), "wall_seconds": wall, "jobs": stats}
    atomic_write_json(os.path.join(out, "results.json"), doc)
    write_csvs(doc, out)
    return doc

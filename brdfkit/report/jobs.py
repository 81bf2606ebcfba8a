"""Report jobs: what to compute, its content hash, and how to run one.

A job is a plain dict (so that it pickles to any executor)::

    {"kind": "check" | "profile" | "reference" | "render" | "study",
     "label": "energy of lambert (seed 0)", "params": {...}, "deps": [hash, ...],
     "hash": sha256 of kind, params, the dependencies' hashes and brdfkit's version}

Everything a job's result depends on is in ``params`` (material dicts, the scene
file's text, settings, seeds, variant), so an unchanged job has an unchanged
hash and a rerun finds it in ``jobs/<hash>/result.json``.  A job writes its files
into a temporary folder that is renamed to ``jobs/<hash>/`` when it is complete:
no half-written job survives a crash.  A failed job writes nothing (it is run
again next time); its error and traceback go into the report.
"""

import hashlib
import json
import os
import shutil
import tempfile
import time
import traceback

from .. import __version__

KINDS = ("check", "profile", "reference", "render", "study")


def job_hash(kind, params, deps=()):
    blob = json.dumps({"kind": kind, "params": params, "deps": sorted(deps),
                       "brdfkit": __version__}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def make_job(kind, label, params, deps=()):
    return {"kind": kind, "label": label, "params": params, "deps": list(deps),
            "hash": job_hash(kind, params, deps)}


def _material_params(material):
    spec = material.spec
    if "xml" in spec:
        with open(spec["xml"], encoding="utf-8") as f:
            spec = {**spec, "xml_text": f.read()}
    return {"name": material.name, "spec": spec}


def _scene_params(scene):
    from .. import scenes
    path = scenes.path_of(scene)
    with open(path, encoding="utf-8") as f:
        return {"scene": scene, "path": path, "text": f.read()}


def plan(spec):
    """The list of jobs for a checked spec (see :mod:`brdfkit.report.spec`)."""
    from ..validate import significance_shares
    jobs = []
    variant, seeds = spec["variant"], spec["seeds"]
    shares = significance_shares(spec["checks"], spec["tolerances"]["significance"])
    r = spec["render"]
    refs = {}
    if r["reference"] is not None:
        for scene in spec["scenes"]:
            job = make_job("reference", f"reference {r['reference'].name} in {scene}",
                           {"variant": variant, "material": _material_params(r["reference"]),
                            "scene": _scene_params(scene), "spp": r["reference_spp"],
                            "res": r["res"], "seed": seeds[0]})
            refs[scene] = job["hash"]
            jobs.append(job)
    for m in spec["materials"]:
        mp = _material_params(m)
        for seed in seeds:
            for check in spec["checks"]:
                jobs.append(make_job("check", f"{check} of {m.name} (seed {seed})",
                                     {"variant": variant, "material": mp, "check": check,
                                      "seed": seed, "significance": shares.get(check)}))
        jobs.append(make_job("profile", f"lobes of {m.name}", {"variant": variant,
                                                               "material": mp}))
        for scene in spec["scenes"]:
            deps = [refs[scene]] if scene in refs else []
            jobs.append(make_job("render", f"{m.name} in {scene}",
                                 {"variant": variant, "material": mp,
                                  "scene": _scene_params(scene), "spp": r["spp"],
                                  "res": r["res"], "seed": seeds[0]}, deps))
    for study in spec["studies"]:
        jobs.append(make_job("study", f"study {study}",
                             {"variant": variant, "study": study,
                              "materials": [_material_params(m) for m in spec["materials"]],
                              "seed": seeds[0]}))
    return jobs


def result_path(out, job_hash_):
    return os.path.join(out, "jobs", job_hash_, "result.json")


def load_cached(out, job):
    path = result_path(out, job["hash"])
    if os.path.exists(path):
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    return None


def ensure_variant(variant):
    import mitsuba as mi

    from .. import set_variant
    if mi.variant() != variant:
        set_variant(variant)


def run_job(job, out):
    """Run one job, writing ``jobs/<hash>/`` atomically; returns its result dict.

    Never raises for a failure of the job itself: the result then has
    ``status == "failed"`` with the error and traceback.
    """
    t0 = time.perf_counter()
    final = os.path.join(out, "jobs", job["hash"])
    os.makedirs(os.path.join(out, "jobs"), exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=f".tmp-{job['hash']}-", dir=os.path.join(out, "jobs"))
    try:
        ensure_variant(job["params"]["variant"])
        data, files = RUNNERS[job["kind"]](job, tmp, out)
        result = {"hash": job["hash"], "kind": job["kind"], "label": job["label"],
                  "status": "ok", "seconds": time.perf_counter() - t0, "data": data,
                  "files": {k: f"jobs/{job['hash']}/{v}" for k, v in files.items()}}
        with open(os.path.join(tmp, "result.json"), "w", encoding="utf-8") as f:
            json.dump(result, f, default=_jsonable)
        if os.path.exists(final):
            shutil.rmtree(final)
        os.rename(tmp, final)
        return result
    except Exception as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        return {"hash": job["hash"], "kind": job["kind"], "label": job["label"],
                "status": "failed", "seconds": time.perf_counter() - t0,
                "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}


def _jsonable(x):
    import numpy as np
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _material(params):
    from ..materials import Material
    spec = dict(params["spec"])
    if "xml_text" in spec:
        spec.pop("xml_text")
    return Material(params["name"], spec)


def _run_check(job, tmp, out):
    from ..validate import CHECKS
    p = job["params"]
    kwargs = {} if p["check"] == "finite" else {"seed": p["seed"]}
    if p["significance"] is not None:
        kwargs["significance"] = p["significance"]
    rec = CHECKS[p["check"]](_material(p["material"]).load(), **kwargs)
    return {"check": p["check"], "seed": p["seed"], "material": p["material"]["name"],
            **rec.to_dict()}, {}


def _run_profile(job, tmp, out):
    from ..lobes import asymmetry_map, in_plane_slices
    bsdf = _material(job["params"]["material"]).load()
    return {"slices": in_plane_slices(bsdf), "asymmetry": asymmetry_map(bsdf)}, {}


def _write_images(result, tmp):
    from ..render import write_outputs
    write_outputs(result, tmp)
    return {"exr": "image.exr", "png": "image.png", "render": "render.json"}


def _run_reference(job, tmp, out):
    from ..render import render_reference
    p = job["params"]
    res = render_reference(p["scene"]["path"], _material(p["material"]), p["spp"], p["res"],
                           p["seed"], progress=False)
    return {"material": p["material"]["name"], "scene": p["scene"]["scene"],
            "spp": p["spp"]}, _write_images(res, tmp)


def _run_render(job, tmp, out):
    from ..comparison import compare_to_reference
    from ..render import read_exr, render
    p = job["params"]
    res = render(p["scene"]["path"], _material(p["material"]), spp=p["spp"], res=p["res"],
                 seed=p["seed"], progress=False)
    files = _write_images(res, tmp)
    data = {**res.record(), "material": p["material"]["name"], "scene": p["scene"]["scene"],
            "metrics": None}
    if job["deps"]:
        ref = read_exr(os.path.join(out, "jobs", job["deps"][0], "image.exr"))
        data["metrics"] = compare_to_reference(res.image, ref,
                                               f"{p['material']['name']} vs reference", tmp)
        files["difference"] = "difference.png"
    return data, files


def _run_study(job, tmp, out):
    from ..studies import STUDIES
    p = job["params"]
    mats = [_material(m) for m in p["materials"]]
    return STUDIES[p["study"]](mats, out_dir=tmp, seed=p["seed"])


RUNNERS = {"check": _run_check, "profile": _run_profile, "reference": _run_reference,
           "render": _run_render, "study": _run_study}

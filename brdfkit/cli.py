"""The ``brdfkit`` command: a thin layer over the library.

Every subcommand parses its arguments, calls library functions that raise, and
prints.  Exit codes mean one thing each, the same for every command (only
:func:`main` maps errors to them; a command returns the outcome of its work):

* 0: everything ran and nothing failed (warnings allowed; with ``check
  --strict`` a warning is a failure);
* 1: a check or study found a failure (a check failed, an expected failure
  passed: XPASS, a fit did not converge);
* 2: bad input, found before any work: bad usage or values (the message names
  the parameter and what is allowed), outputs that cannot be written, a report
  folder another run holds, an environment problem (no libLLVM, no GPU for a
  ``cuda_*`` variant);
* 3: something could not run: a material or job raised (the others still ran;
  tracebacks in the report or JSON, a one-line summary on stderr), or brdfkit
  itself crashed (traceback on stderr).  3 wins over 1;
* 130: interrupted (Ctrl-C); what finished is written.
"""

import argparse
import json
import os
import sys
import time

from .errors import BrdfkitError, ParameterError
from .threads import denormals_flushed
from .variant import DEFAULT_VARIANT, SUPPORTED_VARIANTS

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def _exit_code(errors=0, failures=0):
    """3 when something could not run, else 1 when something failed, else 0."""
    return EXIT_ERROR if errors else EXIT_FAILED if failures else EXIT_OK


def _errors_line(what, errors):
    """The one-line stderr summary of things that could not run."""
    first = errors[0]
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    print(f"brdfkit: error: {len(errors)} {what} could not run: {first}{more}",
          file=sys.stderr)


class UsageError(BrdfkitError):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{self.prog}: {message}")


def _positive_int(name, lo=1, hi=None):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}")
        if value < lo or (hi is not None and value > hi):
            rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"{name} must be {rng}, got {value}")
        return value
    return parse


def _add_variant(p, default=DEFAULT_VARIANT):
    p.add_argument("--variant", default=default, choices=SUPPORTED_VARIANTS, metavar="V",
                   help=f"Mitsuba variant, one of {', '.join(SUPPORTED_VARIANTS)} "
                        f"(default {default})")


def _add_import(p):
    p.add_argument("--import", dest="import_files", action="append", default=[],
                   metavar="FILE.py",
                   help="Python file to run after the variant is set, e.g. to register a "
                        "BSDF (repeatable)")


def _import_files(args):
    """Run the --import files; returns their records."""
    from .plugins import import_plugin_file
    return [import_plugin_file(path) for path in args.import_files]


MATERIAL_HELP = ("catalog name, registered BSDF plugin name, inline JSON dict, FILE.xml "
                 "(a <bsdf>, or a <scene> with one) or FILE.xml#id")


def cmd_doctor(args):
    from .doctor import diagnose, format_report
    facts = diagnose()
    print(json.dumps(facts, indent=2) if args.json else format_report(facts))
    return 0


def cmd_materials(args):
    from . import models
    if args.models:
        for m in models.models():
            print(f"{m.name} (plugin {m.plugin}; {m.family}, {m.lobe}): {m.description}")
            for p in m.parameters:
                print(f"    {p.name:<22}{p.allowed()}, default {p.default}: {p.doc}")
            if m.strategies:
                print(f"    strategies: {', '.join(m.strategies)}")
            if m.fit:
                print(f"    fit: {', '.join(f.name for f in m.fit.free)}")
        return 0
    print(f"{'name':<20}{'family':<18}{'lobe':<13}description")
    for model, preset in models.presets():
        print(f"{preset.name:<20}{model.family:<18}{model.lobe:<13}{preset.description}")
        if args.verbose:
            print(f"{'':<20}{json.dumps(model.spec(**preset.params))}")
    return 0


def cmd_check(args):
    from . import set_variant
    from .check import Isolated, check_material_alone, format_table, parse_tolerances, \
        uses_plugins
    from .io import atomic_write_json, check_output_file
    from .materials import resolve
    from .plugins import registered_names
    tolerance = parse_tolerances(args.tolerance)
    if args.json:
        check_output_file(args.json, "--json")
    mats = [resolve(m) for m in args.materials]
    set_variant(args.variant)
    records_ = _import_files(args)
    for m in mats:
        m.load()
    records = []
    width = max(len(m.name) for m in mats)
    # Materials of the user's plugin files are checked in a child process: a plugin
    # that crashes it fails its own material, named, and the rest are still written.
    names = registered_names()
    isolated = Isolated(args.variant, records_) if any(uses_plugins(m, names)
                                                       for m in mats) else None

    def write_json(interrupted=False):
        if args.json:
            atomic_write_json(args.json, {"variant": args.variant, "seed": args.seed,
                                          "significance": args.significance,
                                          "tolerance": tolerance, "strict": args.strict,
                                          "interrupted": interrupted, "results": records})
    kwargs = dict(seed=args.seed, significance=args.significance, tolerance=tolerance,
                  strict=args.strict)
    try:
        for m in mats:
            if isolated is not None and uses_plugins(m, names):
                records.append(isolated.check(m, **kwargs))
            else:
                records.append(check_material_alone(m, **kwargs))
            print(format_table(records[-1:], width, header=len(records) == 1), flush=True)
    except KeyboardInterrupt:           # what finished is written, then exit 130
        write_json(interrupted=True)
        raise KeyboardInterrupt(f"{len(records)} of {len(mats)} materials checked"
                                + (f"; their results are in {args.json}" if args.json else ""))
    finally:
        if isolated is not None:
            isolated.close(cancel=True)
    write_json()
    errors = [f"{r['material']} {name}: {c['error']}" for r in records
              for name, c in r["checks"].items() if c.get("verdict") == "error"]
    if errors:
        _errors_line("checks", errors)
    return _exit_code(errors, [r for r in records if not r["passed"]])


def cmd_scenes(args):
    from .scenes import SCENE_DIR, available, defaults
    listed = available()
    width = max([len(n) for n in listed] + [11]) + 2
    for name, text in listed.items():
        print(f"{name:<{width}}{text}")
        if args.verbose:
            params = ", ".join(f"{k}={v}" for k, v in defaults(name).items())
            print(f"{'':<{width}}parameters: {params}")
    print(f"\n(scene files in {SCENE_DIR}; pass your own with --scene FILE.xml)")
    return 0


def cmd_render(args):
    from . import set_variant
    from .comparison import format_summary, run_comparison
    from .io import check_output_dir
    from .materials import resolve
    from .scenes import path_of
    path_of(args.scene)
    mats = [resolve(m) for m in args.materials]
    ref = resolve(args.reference) if args.reference else None
    out = check_output_dir(args.out or os.path.join("reports", "render", os.path.splitext(
        os.path.basename(args.scene))[0]), "--out")
    set_variant(args.variant)
    _import_files(args)
    summary = run_comparison(args.scene, mats, out, spp=args.spp, res=args.res,
                             seed=args.seed, reference_material=ref,
                             reference_spp=args.reference_spp)
    print(format_summary(summary))
    print(f"\nwrote {out}/ (panel.png, comparison.json, one folder per material)")
    errors = [f"{r['material']}: {r['error']}" for r in summary["materials"]
              if r.get("status") == "error"]
    if (summary["reference"] or {}).get("status") == "error":
        errors.append(f"reference {summary['reference']['material']}: "
                      f"{summary['reference']['error']}")
    if errors:
        _errors_line("renders", errors)
    return _exit_code(errors)


def cmd_report(args):
    from .io import check_output_dir
    from .report import load_spec, run_report
    from .report.executors import check_executor
    from .report.html import write_html
    from .report.lock import FolderLock
    if args.html_only:
        results = os.path.join(args.html_only, "results.json")
        if not os.path.isfile(results):
            raise UsageError(f"--html-only {args.html_only}: no results.json there")
        check_output_dir(args.html_only, "--html-only")
        with FolderLock(args.html_only, wait=args.wait):
            try:
                path = write_html(args.html_only)
            except (OSError, ValueError) as exc:
                raise UsageError(f"--html-only {args.html_only}: {results} cannot be read "
                                 f"({type(exc).__name__}: {exc})") from None
        print(f"wrote {path}")
        return EXIT_OK
    check_executor(args.executor, args.scheduler, args.workers)
    spec = load_spec(args.spec, plugins=args.import_files)
    out = check_output_dir(args.out or os.path.join("reports", spec["name"]), "--out")
    t0 = time.perf_counter()
    doc = run_report(spec, out=out, executor=args.executor, scheduler=args.scheduler,
                     workers=args.workers, wait=args.wait, force=args.force,
                     job_timeout=args.job_timeout)
    jobs = doc["run"]["jobs"]
    counts = doc["counts"]
    shown = ", ".join(f"{counts.get(r, 0)} {r}" for r in ("pass", "warn", "FAIL", "xfail",
                                                           "XPASS", "error")
                      if counts.get(r) or r in ("pass", "warn", "FAIL"))
    pruned = f", {jobs['pruned']} stale removed" if jobs.get("pruned") else ""
    print(f"{jobs['total']} jobs ({jobs['computed']} computed, {jobs['cached']} cached, "
          f"{jobs['failed']} failed{pruned}); checks: {shown}")
    for f in doc["study_failures"]:
        print(f"study {f['study']}: {f['message']}")
    page = os.path.join(out, "index.html")
    print(f"report: {page}  ({time.perf_counter() - t0:.1f} s)")
    if doc["failures"]:
        _errors_line("jobs", [f"{f['label']}: {f['error']}; tracebacks in {page}#failures"
                              for f in doc["failures"]])
    return {"ok": EXIT_OK, "fail": EXIT_FAILED}.get(doc["outcome"], EXIT_ERROR)


def _study_settings(args):
    """The ``Config`` fields a ``brdfkit study`` command line sets (materials resolved)."""
    from .materials import resolve
    if args.study == "convergence":
        return {"scene": args.scene, "materials": tuple(resolve(m) for m in args.materials),
                "strategies": tuple(args.strategies) if args.strategies else None,
                "res": args.res, "reference_spp": args.reference_spp,
                "target": args.target, "repeats": args.repeats,
                "references": _reference_pairs(args.references),
                **_given(min_seconds=args.min_seconds)}
    if args.study == "stability":
        from .variant import working_variants
        return {"variants": tuple(args.variants or [v for v in working_variants()
                                                    if not v.startswith("scalar_")])}
    if args.study == "fit":
        scene = args.scene[0] if args.scene and len(args.scene) == 1 else \
            (tuple(args.scene) if args.scene else None)
        return {"references": tuple(resolve(m) for m in args.references),
                "max_theta": args.max_theta, "fit_kd": args.fit_kd, "model": args.model,
                "space": args.space, "scene": scene, "spp": args.spp, "res": args.res,
                "iterations": args.iterations, "reference_spp": args.reference_spp}
    if args.study == "measured":
        from .studies.measured import measured_materials
        scene = tuple(args.scene) if args.scene else None
        return {"references": measured_materials(args.references),
                "models": tuple(args.model or ()), "metric": args.metric,
                "max_theta": args.max_theta, "scene": scene, "res": args.res,
                "reference_spp": args.reference_spp, "tolerance": args.tolerance,
                **_given(target=args.target, repeats=args.repeats,
                         min_seconds=args.min_seconds)}
    from .studies.base import check_scene
    for scene in args.scene:            # a bad --scene fails here, before any work
        check_scene(lambda field: "--scene", "scene", scene)
    return {"scenes": tuple(args.scene),
            "references": tuple(resolve(m) for m in args.references),
            "tolerance": args.tolerance,
            **_given(target=args.target, res=args.res, reference_spp=args.reference_spp,
                     repeats=args.repeats, min_seconds=args.min_seconds)}


def _given(**options):
    """The options given on the command line (None: left to the Config's default)."""
    return {k: v for k, v in options.items() if v is not None}


def _reference_pairs(pairs):
    """``--reference MATERIAL=REFERENCE`` pairs as ``{material name: Material}``."""
    from .materials import resolve
    out = {}
    for pair in pairs or ():
        name, sep, ref = pair.partition("=")
        if not sep or not name or not ref:
            raise ParameterError("--reference", pair, "MATERIAL=REFERENCE: a study "
                                 "material's name, '=', and its exact reference (a material "
                                 "as on the command line), e.g. lambert=orennayar-0.3")
        try:
            out[name] = resolve(ref)
        except ParameterError as exc:
            raise ParameterError(f"--reference {name}", ref, exc.allowed) from None
    return out


def cmd_study(args):
    from . import set_variant
    from .io import atomic_write_json, check_output_dir, check_output_file
    from .studies import module
    study = module(args.study)
    out = check_output_dir(args.out or os.path.join("reports", f"study-{args.study}"), "--out")
    if args.json:
        check_output_file(args.json, "--json")
    config = study.Config(**_study_settings(args), seed=args.seed).check("--")
    if getattr(study, "JIT_ONLY", False) and args.variant.startswith("scalar_"):
        raise ParameterError("--variant", args.variant,
                             f"a JIT variant for study {args.study} (llvm_ad_rgb, "
                             f"llvm_ad_spectral, cuda_ad_rgb, cuda_ad_spectral)")
    set_variant(args.variant)
    _import_files(args)
    for m in config.all_materials():
        m.load()                        # bad materials fail before any work
    data = study.run(config)
    if args.json:                       # the data first: a figure that fails loses nothing
        atomic_write_json(args.json, data)
    data["files"] = study.figures(data, out)
    if args.json:
        atomic_write_json(args.json, data)
    print("\n".join(study.summary(data)))
    print(f"\nfigures in {out}/" + (f"; JSON in {args.json}" if args.json else ""))
    failures = list(data.get("failures", []))
    for line in failures:
        print(f"FAILED: {line}")
    errors = [f"{e['material']}: {e['error']}" for e in data.get("errors", [])]
    if errors:
        _errors_line("materials", errors)
    return _exit_code(errors, failures)


def _nonneg_float(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}")
        if not (v > 0 and v != float("inf")):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {v}")
        return v
    return parse


def _add_min_seconds(q):
    q.add_argument("--min-seconds", type=_nonneg_float("--min-seconds"),
                   help="the least duration of each timed render (default 0.25 s; longer "
                        "is steadier on a loaded machine)")


def _probability(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--significance must be a number, got {text!r}")
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"--significance must be in (0, 1), got {value}")
    return value


def build_parser():
    parser = _Parser(prog="brdfkit", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("doctor", help="versions, libLLVM, working variants, CUDA, CPU")
    p.add_argument("--json", action="store_true", help="print the facts as JSON")
    p.set_defaults(func=cmd_doctor)

    p = sub.add_parser("materials", help="list the material catalog")
    p.add_argument("-v", "--verbose", action="store_true", help="also print each dict")
    p.add_argument("--models", action="store_true",
                   help="list the registered models with their parameters instead")
    p.set_defaults(func=cmd_materials)

    p = sub.add_parser("check", help="validate BSDFs: energy, reciprocity, sampling, finite")
    _add_variant(p)
    p.add_argument("--seed", type=_positive_int("--seed", 0), default=0)
    p.add_argument("--significance", type=_probability, default=0.01,
                   help="probability that a correct BSDF fails, per material (default 0.01)")
    _add_import(p)
    p.add_argument("--tolerance", action="append", default=[], metavar="CHECK=VALUE",
                   help="practical tolerance of a check's effect sizes (relative; defaults "
                        "energy=0.01, sampling=0.01, reciprocity=0.01; repeatable): a "
                        "significant finding within it is a warning, beyond it a failure")
    p.add_argument("--strict", action="store_true",
                   help="treat warnings as failures (exit 1)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.add_argument("materials", nargs="+", metavar="MATERIAL", help=MATERIAL_HELP)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("scenes", help="list the comparison scenes")
    p.add_argument("-v", "--verbose", action="store_true", help="also list parameters")
    p.set_defaults(func=cmd_scenes)

    p = sub.add_parser("render", help="render materials side by side, with metrics "
                                      "against a reference")
    p.add_argument("--scene", required=True, help="scene name (brdfkit scenes) or XML file")
    p.add_argument("--spp", type=_positive_int("--spp", 1, 1 << 20), default=64)
    p.add_argument("--res", type=_positive_int("--res", 4, 4096), default=128)
    _add_variant(p)
    p.add_argument("--seed", type=_positive_int("--seed", 0), default=0)
    p.add_argument("--out", help="output folder (default reports/render/<scene>)")
    p.add_argument("--reference", metavar="MATERIAL",
                   help="render a converged reference of MATERIAL and compare against it")
    p.add_argument("--reference-spp", type=_positive_int("--reference-spp", 1, 1 << 20),
                   help="spp of the reference (default max(1024, 16 x spp))")
    _add_import(p)
    p.add_argument("materials", nargs="+", metavar="MATERIAL", help=MATERIAL_HELP)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("report", help="validate, render and study materials; write an HTML "
                                      "report (the main job)")
    p.add_argument("spec", nargs="?", metavar="SPEC.toml",
                   help="report spec (default: the shipped default spec)")
    p.add_argument("--out", help="output folder (default reports/<spec name>/)")
    p.add_argument("--executor", choices=("local", "dask"), default="local")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address, tcp://host:port (default: a LocalCluster)")
    p.add_argument("--workers", type=_positive_int("--workers", 1, 256),
                   help="worker processes (default: min(2, CPUs))")
    p.add_argument("--html-only", metavar="DIR",
                   help="re-render DIR/index.html from DIR/results.json without running jobs")
    p.add_argument("--wait", action="store_true",
                   help="if another run is writing the same folder, wait for it to finish "
                        "(default: exit 2 at once, naming its pid)")
    p.add_argument("--job-timeout", type=float, metavar="SECONDS",
                   help="a job running longer is killed and fails alone (default: the "
                        "spec's job_timeout, 3600)")
    p.add_argument("--force", action="store_true",
                   help="write into an --out folder that holds files and is not a brdfkit "
                        "report (refused by default); brdfkit still removes only files "
                        "it wrote")
    _add_import(p)
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("study", help="studies: convergence, stability, fit, select, measured")
    studies = p.add_subparsers(dest="study", required=True, parser_class=_Parser)
    common = _Parser(add_help=False)
    _add_variant(common)
    common.add_argument("--seed", type=_positive_int("--seed", 0), default=0)
    common.add_argument("--out", help="folder for the figures (default reports/study-NAME)")
    common.add_argument("--json", metavar="PATH", help="write the study's data as JSON")
    _add_import(common)
    q = studies.add_parser("convergence", parents=[common],
                           help="error against spp and time per material and strategy")
    q.add_argument("--scene", required=True)
    q.add_argument("--strategies", nargs="+", metavar="S",
                   help="lobe cosine uniform emitter bsdf mis (default: all that apply)")
    q.add_argument("--res", type=_positive_int("--res", 4, 4096), default=64)
    q.add_argument("--reference-spp", type=_positive_int("--reference-spp", 2, 1 << 20),
                   default=4096)
    q.add_argument("--target", type=_nonneg_float("--target"), default=1e-3,
                   help="relMSE of the time to error (default 1e-3)")
    q.add_argument("--reference", "--references", dest="references", action="append",
                   metavar="MATERIAL=REFERENCE",
                   help="an exact reference of a material, for its bias floor and the "
                        "crossover time (repeatable)")
    q.add_argument("--repeats", type=_positive_int("--repeats", 2, 64), default=3,
                   help="timed renders per series (default 3)")
    _add_min_seconds(q)
    q.add_argument("materials", nargs="+", metavar="MATERIAL")
    q = studies.add_parser("stability", parents=[common],
                           help="where models and strategies fail, over parameters and angles")
    q.add_argument("--variants", nargs="+", choices=SUPPORTED_VARIANTS, metavar="V",
                   help="variants to sweep (default: every vectorised one that works here)")
    q = studies.add_parser("fit", parents=[common],
                           help="fit an empirical model (default normalised Phong) to "
                                "references")
    q.add_argument("--max-theta", type=float, default=60.0, metavar="DEG")
    q.add_argument("--fit-kd", action="store_true", help="fit kd too (kd + ks <= 1)")
    q.add_argument("--model", default="phong", metavar="NAME",
                   help="the empirical model to fit (default phong)")
    q.add_argument("--space", choices=("brdf", "image", "both"), default="brdf",
                   help="fit in BRDF space (default), to the reference's image in --scene by "
                        "differentiable rendering, or both")
    q.add_argument("--scene", action="append", metavar="S",
                   help="the scene of the image fit and of every fit's image error (ΔE2000); "
                        "may be given several times")
    q.add_argument("--spp", type=_positive_int("--spp", 1, 1 << 20), default=16,
                   help="samples per pixel of the image fit's renders (default 16)")
    q.add_argument("--res", type=_positive_int("--res", 4, 4096), default=32,
                   help="image width and height of the image fit and errors (default 32)")
    q.add_argument("--iterations", type=_positive_int("--iterations", 1, 1000), default=20,
                   help="the image fit's L-BFGS-B iterations at most (default 20)")
    q.add_argument("--reference-spp", type=_positive_int("--reference-spp", 1, 1 << 20),
                   default=256, help="spp of the converged renders (default 256)")
    q.add_argument("references", nargs="+", metavar="REFERENCE")
    q = studies.add_parser("select", parents=[common],
                           help="per reference and scene, the cheapest model (by time to a "
                                "noise target) within a ΔE2000 tolerance")
    q.add_argument("--scene", action="append", required=True, metavar="SCENE",
                   help="a scene name or XML file (repeatable: one column each)")
    q.add_argument("--tolerance", type=_nonneg_float("--tolerance"), required=True)
    q.add_argument("--target", type=_nonneg_float("--target"),
                   help="relMSE noise target of the cost (default 1e-3)")
    q.add_argument("--res", type=_positive_int("--res", 4, 4096), help="default 32")
    q.add_argument("--reference-spp", type=_positive_int("--reference-spp", 2, 1 << 20),
                   help="spp of the converged renders (default 256)")
    q.add_argument("--repeats", type=_positive_int("--repeats", 1),
                   help="timed renders per code path and scene (default 2)")
    _add_min_seconds(q)
    q.add_argument("references", nargs="+", metavar="REFERENCE")
    q = studies.add_parser("measured", parents=[common],
                           help="every model fitted to measured materials (MERL files or "
                                "folders), ranked as Ngan et al. did")
    q.add_argument("--model", action="append", metavar="NAME",
                   help="a model to fit (repeatable; default: every model with a fit)")
    q.add_argument("--metric", choices=("cuberoot", "log", "l2"), default="cuberoot",
                   help="the fit's error: Ngan et al.'s cube root (default), log or l2")
    q.add_argument("--max-theta", type=float, default=80.0, metavar="DEG")
    q.add_argument("--scene", action="append", metavar="S",
                   help="a scene for the image errors and the select matrix (repeatable)")
    q.add_argument("--res", type=_positive_int("--res", 4, 4096), default=32)
    q.add_argument("--reference-spp", type=_positive_int("--reference-spp", 2, 1 << 20),
                   default=256, help="spp of the converged renders (default 256)")
    q.add_argument("--tolerance", type=_nonneg_float("--tolerance"), default=2.0,
                   help="mean ΔE2000 (noise removed) a model may differ by (default 2)")
    q.add_argument("--target", type=_nonneg_float("--target"),
                   help="relMSE noise target of the cost (default 1e-3)")
    q.add_argument("--repeats", type=_positive_int("--repeats", 1),
                   help="timed renders per code path and scene (default 2)")
    _add_min_seconds(q)
    q.add_argument("references", nargs="+", metavar="FOLDER|FILE|MATERIAL")
    for q in (p,):
        q.set_defaults(func=cmd_study)
    return parser


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
        with denormals_flushed():    # every launch computes as on nanothread's workers
            return args.func(args)
    except KeyboardInterrupt as exc:
        print(f"brdfkit: interrupted{': ' + str(exc) if str(exc) else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrdfkitError as exc:
        print(f"brdfkit: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:             # output piped into `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except Exception as exc:            # a crash: not a check result, so not exit 1
        import traceback
        traceback.print_exc()
        print(f"brdfkit: error: brdfkit itself failed: {type(exc).__name__}: {exc}",
              file=sys.stderr)
        return EXIT_ERROR


def console():
    """The ``brdfkit`` command: :func:`main`, then exit with its code.  Once main has
    returned or raised, the outcome is decided and written: a Ctrl-C that arrives
    while main prints its message, or while the interpreter exits (Dask's and the
    process pool's exit handlers run then), is ignored (exit 130 if main was
    interrupted), so that it cannot turn the exit code into a death by SIGINT."""
    import signal
    try:
        try:
            code = main()
        finally:                        # from here on, Ctrl-C changes nothing
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    except KeyboardInterrupt:           # one that arrived inside main's own handler
        code = EXIT_INTERRUPTED
    sys.exit(code)


if __name__ == "__main__":
    console()

"""The ``brdfkit`` command: a thin layer over the library.

Every subcommand parses its arguments, calls library functions that raise, and
prints.  Only :func:`main` maps errors to exit codes:

* 0: success (and, for ``check``, every check passed);
* 1: a check failed;
* 2: bad usage or input (the message names the parameter and what is allowed),
  or an environment problem (no libLLVM, no GPU for a ``cuda_*`` variant);
* 130: interrupted (Ctrl-C).
"""

import argparse
import json
import os
import sys
import time

from .errors import BrdfkitError
from .variant import DEFAULT_VARIANT, SUPPORTED_VARIANTS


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


def cmd_doctor(args):
    from .doctor import diagnose, format_report
    facts = diagnose()
    print(json.dumps(facts, indent=2) if args.json else format_report(facts))
    return 0


def cmd_materials(args):
    from .materials import catalog
    for name, (spec, text) in catalog().items():
        print(f"{name:<18}{text}")
        if args.verbose:
            print(f"{'':<18}{json.dumps(spec)}")
    return 0


def cmd_check(args):
    from . import set_variant
    from .check import check_material, format_table, import_plugin_file
    from .io import atomic_write_json
    from .materials import resolve
    mats = [resolve(m) for m in args.materials]
    set_variant(args.variant)
    if args.import_file:
        import_plugin_file(args.import_file)
    for m in mats:
        m.load()
    records = []
    width = max(len(m.name) for m in mats)
    for m in mats:
        records.append(check_material(m, seed=args.seed, significance=args.significance))
        print(format_table(records[-1:], width, header=len(records) == 1), flush=True)
    if args.json:
        atomic_write_json(args.json, {"variant": args.variant, "seed": args.seed,
                                      "significance": args.significance, "results": records})
    return 0 if all(r["passed"] for r in records) else 1


def cmd_scenes(args):
    from .scenes import SCENE_DIR, available, defaults
    for name, text in available().items():
        print(f"{name:<13}{text}")
        if args.verbose:
            params = ", ".join(f"{k}={v}" for k, v in defaults(name).items())
            print(f"{'':<13}parameters: {params}")
    print(f"\n(scene files in {SCENE_DIR}; pass your own with --scene FILE.xml)")
    return 0


def cmd_render(args):
    from . import set_variant
    from .comparison import format_summary, run_comparison
    from .materials import resolve
    from .scenes import path_of
    path_of(args.scene)
    mats = [resolve(m) for m in args.materials]
    ref = resolve(args.reference) if args.reference else None
    set_variant(args.variant)
    out = args.out or os.path.join("reports", "render", os.path.splitext(
        os.path.basename(args.scene))[0])
    summary = run_comparison(args.scene, mats, out, spp=args.spp, res=args.res,
                             seed=args.seed, reference_material=ref,
                             reference_spp=args.reference_spp)
    print(format_summary(summary))
    print(f"\nwrote {out}/ (panel.png, comparison.json, one folder per material)")
    return 0


def cmd_report(args):
    from .report import load_spec, run_report
    from .report.html import write_html
    if args.html_only:
        if not os.path.isfile(os.path.join(args.html_only, "results.json")):
            raise UsageError(f"--html-only {args.html_only}: no results.json there")
        print(f"wrote {write_html(args.html_only)}")
        return 0
    spec = load_spec(args.spec)
    out = args.out or os.path.join("reports", spec["name"])
    t0 = time.perf_counter()
    doc = run_report(spec, out=out, executor=args.executor, scheduler=args.scheduler,
                     workers=args.workers)
    jobs = doc["run"]["jobs"]
    fails = sum(1 for r in doc["summary"] if r["result"] != "pass")
    print(f"{jobs['total']} jobs ({jobs['computed']} computed, {jobs['cached']} cached, "
          f"{jobs['failed']} failed); {fails} check results not passing")
    print(f"report: {os.path.join(out, 'index.html')}  ({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_study(args):
    from . import set_variant
    from .io import atomic_write_json
    from .materials import resolve
    from .scenes import path_of
    from .studies import module
    study = module(args.study)
    out = args.out or os.path.join("reports", f"study-{args.study}")
    if getattr(args, "scene", None):
        path_of(args.scene)
    if args.study == "fit" and not 0 < args.max_theta < 90:
        raise UsageError(f"--max-theta must be in (0, 90) degrees, got {args.max_theta}")
    names = {"convergence": "materials", "fit": "references", "select": "reference"}
    mats = getattr(args, names[args.study], None) if args.study in names else None
    mats = [resolve(m) for m in mats] if isinstance(mats, list) else \
        (resolve(mats) if mats else None)
    variants = None
    if args.study == "stability":
        from .variant import working_variants
        variants = args.variants or [v for v in working_variants() if not v.startswith("scalar_")]
    set_variant(args.variant)
    if args.study == "convergence":
        data = study.run(args.scene, mats, strategies=args.strategies, res=args.res,
                         reference_spp=args.reference_spp, seed=args.seed)
    elif args.study == "stability":
        data = study.run(variants=variants, seed=args.seed)
    elif args.study == "fit":
        data = study.run(mats, max_theta=args.max_theta, fit_kd=args.fit_kd, seed=args.seed)
    else:
        data = study.run(args.scene, mats, args.tolerance, seed=args.seed)
    data["files"] = study.figures(data, out)
    if args.json:
        atomic_write_json(args.json, data)
    print("\n".join(study.summary(data)))
    print(f"\nfigures in {out}/" + (f"; JSON in {args.json}" if args.json else ""))
    return 0


def _nonneg_float(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}")
        if not v > 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {v}")
        return v
    return parse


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
    p.set_defaults(func=cmd_materials)

    p = sub.add_parser("check", help="validate BSDFs: energy, reciprocity, sampling, finite")
    _add_variant(p)
    p.add_argument("--seed", type=_positive_int("--seed", 0), default=0)
    p.add_argument("--significance", type=_probability, default=0.01,
                   help="probability that a correct BSDF fails, per material (default 0.01)")
    p.add_argument("--import", dest="import_file", metavar="FILE.py",
                   help="Python file to run after the variant is set (to register a BSDF)")
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.add_argument("materials", nargs="+", metavar="MATERIAL",
                   help="catalog name, inline JSON dict, or XML file with one <bsdf>")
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
    p.add_argument("materials", nargs="+", metavar="MATERIAL")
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
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("study", help="studies: convergence, stability, fit, select")
    studies = p.add_subparsers(dest="study", required=True, parser_class=_Parser)
    common = _Parser(add_help=False)
    _add_variant(common)
    common.add_argument("--seed", type=_positive_int("--seed", 0), default=0)
    common.add_argument("--out", help="folder for the figures (default reports/study-NAME)")
    common.add_argument("--json", metavar="PATH", help="write the study's data as JSON")
    q = studies.add_parser("convergence", parents=[common],
                           help="error against spp and time per material and strategy")
    q.add_argument("--scene", required=True)
    q.add_argument("--strategies", nargs="+", metavar="S",
                   help="lobe cosine uniform emitter bsdf mis (default: all that apply)")
    q.add_argument("--res", type=_positive_int("--res", 4, 4096), default=64)
    q.add_argument("--reference-spp", type=_positive_int("--reference-spp", 1, 1 << 20),
                   default=4096)
    q.add_argument("materials", nargs="+", metavar="MATERIAL")
    q = studies.add_parser("stability", parents=[common],
                           help="where models and strategies fail, over parameters and angles")
    q.add_argument("--variants", nargs="+", choices=SUPPORTED_VARIANTS, metavar="V",
                   help="variants to sweep (default: every vectorised one that works here)")
    q = studies.add_parser("fit", parents=[common],
                           help="fit normalised Phong to microfacet references")
    q.add_argument("--max-theta", type=float, default=60.0, metavar="DEG")
    q.add_argument("--fit-kd", action="store_true", help="fit kd too (kd + ks <= 1)")
    q.add_argument("references", nargs="+", metavar="REFERENCE")
    q = studies.add_parser("select", parents=[common],
                           help="the cheapest model within a ΔE2000 tolerance in a scene")
    q.add_argument("--scene", required=True)
    q.add_argument("--tolerance", type=_nonneg_float("--tolerance"), required=True)
    q.add_argument("reference", metavar="REFERENCE")
    for q in (p,):
        q.set_defaults(func=cmd_study)
    return parser


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except KeyboardInterrupt as exc:
        print(f"brdfkit: interrupted{': ' + str(exc) if str(exc) else ''}", file=sys.stderr)
        return 130
    except BrdfkitError as exc:
        print(f"brdfkit: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

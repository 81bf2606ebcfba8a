"""Assertions for a BSDF plugin's own unit tests.

Each takes a BSDF object, a ``mi.load_dict`` dict or a material written as on the
command line (``"lambert"``, ``"ggx-0.1"``; the variant must be set and the plugin
registered, e.g. by :func:`brdfkit.set_variant` and ``mi.register_bsdf``) and raises ``AssertionError`` with the figures when the
check's verdict is ``fail`` (and, with ``strict=True``, ``warn``: a significant
finding within the practical tolerance).  Other keyword arguments go to the
check (see :mod:`brdfkit.validate`), e.g. ``tolerance=0.001``.

>>> import brdfkit, mitsuba as mi
>>> _ = brdfkit.set_variant("llvm_ad_rgb")
>>> assert_energy_conserving({"type": "lambert", "reflectance": 0.9})
>>> assert_energy_conserving({"type": "lambert", "reflectance": 1.2})
Traceback (most recent call last):
...
AssertionError: energy: max albedo 1.2000 at 0 deg; albedo > 1 at 0, 6, 12, ...
"""

from .threads import exr_safe
from .validate import CHECKS, validate


def as_bsdf(bsdf):
    """A BSDF object from what the assertions accept: a BSDF, a ``mi.load_dict`` dict,
    or a material as the command line writes it (catalog name, plugin name, inline
    JSON, FILE.xml)."""
    import mitsuba as mi
    if isinstance(bsdf, dict):
        with exr_safe():                # a bitmap texture may be an EXR
            return mi.load_dict(bsdf)
    if isinstance(bsdf, str):
        from .materials import resolve
        return resolve(bsdf).load()
    if isinstance(bsdf, mi.BSDF):
        return bsdf
    raise TypeError(f"bsdf must be a mitsuba BSDF, a mi.load_dict dict or a material name "
                    f"(as on the command line), not {type(bsdf).__name__}")


def _check_tolerance(tolerance):
    """A practical tolerance is a finite number >= 0 (as the command line requires)."""
    from .errors import ParameterError
    if tolerance is None:
        return
    ok = not isinstance(tolerance, bool) and isinstance(tolerance, (int, float)) and \
        0 <= tolerance < float("inf")
    if not ok:
        raise ParameterError("tolerance", tolerance, "a finite number >= 0")


def _shorten(text, limit=60):
    return text if len(text) <= limit else text[:limit].rsplit(",", 1)[0] + ", ..."


def _bad(rec, strict):
    return rec.verdict == "fail" or (strict and rec.verdict == "warn")


def _assert(name, bsdf, strict=False, **kwargs):
    _check_tolerance(kwargs.get("tolerance"))
    rec = CHECKS[name](as_bsdf(bsdf), **kwargs)
    if _bad(rec, strict):
        raise AssertionError(f"{name}: {_shorten(rec.summary)}") from _Details(rec)


class _Details(Exception):
    """Carries the full record, shown as the cause of the AssertionError."""

    def __init__(self, rec):
        import json
        super().__init__(json.dumps(rec.to_dict(), indent=1, default=str)[:4000])


def assert_energy_conserving(bsdf, strict=False, **kwargs):
    """Albedo <= 1 at every incident angle, and ``eval`` agrees with ``sample`` on it."""
    _assert("energy", bsdf, strict, **kwargs)


def assert_reciprocal(bsdf, strict=False, **kwargs):
    """f(wi, wo) = f(wo, wi) to float32 precision (generalised for refraction)."""
    _assert("reciprocity", bsdf, strict, **kwargs)


def assert_sampling_matches_pdf(bsdf, strict=False, **kwargs):
    """Chi-square of ``sample`` against ``pdf``; mass, pdf and weight consistency."""
    _assert("sampling", bsdf, strict, **kwargs)


def assert_finite(bsdf, strict=False, **kwargs):
    """No NaN, Inf or negative value on adversarial inputs."""
    _assert("finite", bsdf, strict, **kwargs)


def assert_valid_bsdf(bsdf, seed=0, significance=0.01, strict=False, tolerance=None):
    """All four checks, with the significance split over them (see :func:`validate`)."""
    if isinstance(tolerance, dict):
        for value in tolerance.values():
            _check_tolerance(value)
    elif tolerance is not None:         # one number: every check's tolerance
        from .validate.record import DEFAULT_TOLERANCES
        _check_tolerance(tolerance)
        tolerance = {name: tolerance for name in DEFAULT_TOLERANCES}
    results = validate(as_bsdf(bsdf), seed=seed, significance=significance,
                       tolerance=tolerance)
    failed = {k: r for k, r in results.items() if _bad(r, strict)}
    if failed:
        raise AssertionError("; ".join(f"{k}: {_shorten(r.summary)}" for k, r in failed.items()))

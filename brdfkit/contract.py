"""The contract every BSDF plugin keeps, as tests: brdfkit's own plugins run it from the
model registry (``tests/test_contract.py``), and users run it on theirs with one line in
a pytest file (the ``brdfkit`` pytest plugin, :mod:`brdfkit.pytest_plugin`, supplies the
options and the report header)::

    from brdfkit.contract import suite
    TestMyBSDF = suite({"type": "my_bsdf"}, plugin="my_bsdf.py")

The laws (one function each, ``check_*``; each raises ``AssertionError`` with the
figures):

* **loads**: with its defaults, from a dict; flags, components, a finite ``eval``; every
  traversed name answers ``has_attribute`` (what Mitsuba's C++ side asks);
* **registry** (a model with a registry entry): the traversed names, defaults and
  ranges are the registry's, choices read-only codes; a value outside a range is refused
  at load time naming the parameter; every ``instead_of`` alternative loads and is traversed in place of
  the parameter it replaces;
* **bad updates**: a value set through ``mi.traverse`` outside its range (NaN for a
  plugin without a registry entry) is refused by ``params.update()`` and the previous
  value kept;
* **updates**: a float parameter changed through ``mi.traverse`` changes ``eval`` and
  compiles no new kernel;
* **weights**: ``sample``'s weight is eval/pdf at its direction, in both transport
  modes;
* **labels**: a sample is labelled with a component whose flags contain its sampled
  type; with the context restricted to one component, every sample is that one's, and
  the components' evals add up to the whole;
* **extremes**: brdfkit's ``finite`` check passes at the ends of every float
  parameter's range (and sweep);
* **reciprocity**: brdfkit's ``reciprocity`` check passes (unless ``reciprocal=False``);
* **laws**: the ``energy`` and ``sampling`` checks pass at the defaults (chi-square of
  ``sample`` against ``pdf``);
* **variants**: it loads, evaluates and samples finitely in every variant asked for
  (those that run here);
* **gradients**: d(eval)/d(parameter) by automatic differentiation agrees with central
  finite differences for every differentiable float parameter.

Every check takes the BSDF's dict ``spec`` (``{"type": NAME, ...}``, the plugin
registered in the current variant) and the registry :class:`~brdfkit.models.Model`
when it has one.
"""

import math

import numpy as np

from . import models
from .errors import ParameterError
from .validate import CHECKS

#: The variants the suite tries by default (those that cannot run here are skipped).
VARIANTS = ("llvm_ad_rgb", "scalar_rgb", "llvm_ad_spectral", "cuda_ad_rgb")
#: Relative agreement of AD and central differences (float32 evaluation).
GRADIENT_RTOL = 0.02

_N = 4096


def _mi():
    import mitsuba as mi
    return mi


def _load(spec):
    return _mi().load_dict(dict(spec))


def _directions(n=_N, seed=7, grazing=False):
    """``n`` pairs (wi, wo) of unit local directions above the surface (numpy)."""
    rng = np.random.default_rng(seed)

    def hemi(m):
        u, v = rng.random(m), rng.random(m)
        z = (1 - u) if not grazing else 1e-4 + (1 - 1e-4) * (1 - u)
        r = np.sqrt(np.maximum(0, 1 - z * z))
        return np.stack([r * np.cos(2 * np.pi * v), r * np.sin(2 * np.pi * v), z], -1)
    return hemi(n), hemi(n)


def _interaction(wi):
    import drjit as dr
    mi = _mi()
    si = dr.zeros(mi.SurfaceInteraction3f, len(wi))
    si.wi = mi.Vector3f(*(mi.Float(np.ascontiguousarray(wi[:, k], np.float32))
                          for k in range(3)))
    if mi.is_spectral:
        si.wavelengths = mi.Spectrum([450.0, 520.0, 600.0, 680.0][:len(si.wavelengths)])
    return si


def _vec(wo):
    mi = _mi()
    return mi.Vector3f(*(mi.Float(np.ascontiguousarray(wo[:, k], np.float32))
                         for k in range(3)))


def _np(value, n=None):
    """A Dr.Jit Float or Spectrum as a (channels, n) numpy array (a literal broadcast
    to ``n`` columns)."""
    a = np.asarray(value, dtype=np.float64)
    a = a.reshape(1, -1) if a.ndim <= 1 else a.reshape(a.shape[0], -1)
    return np.broadcast_to(a, (a.shape[0], n)) if n is not None and a.shape[1] != n else a


def _scalar_variant():
    return not _mi().variant().startswith(("llvm", "cuda"))


def _pairs(n=_N, **kw):
    return _directions(min(n, 64) if _scalar_variant() else n, **kw)


def _eval(bsdf, wi, wo, ctx=None):
    """(f cos, pdf) as numpy arrays, one query per pair (a loop in scalar variants)."""
    mi = _mi()
    ctx = ctx or mi.BSDFContext()
    if _scalar_variant():
        vals, pdfs = [], []
        for a, b in zip(wi, wo):
            si = _mi().SurfaceInteraction3f()
            si.wi = mi.Vector3f(*map(float, a))
            v, p = bsdf.eval_pdf(ctx, si, mi.Vector3f(*map(float, b)))
            vals.append(np.asarray(v, dtype=np.float64).ravel())
            pdfs.append(float(p))
        return np.array(vals).T, np.array(pdfs)
    v, p = bsdf.eval_pdf(ctx, _interaction(wi), _vec(wo))
    return _np(v), _np(p)[0]


# -- the laws ------------------------------------------------------------------------

def _defaults(plugin, model):
    """The dict that loads ``plugin`` with its defaults: its type alone, or the registry
    entry's ``example()`` for a plugin that needs a file."""
    if model is not None and model.example is not None:
        return model.example()
    return {"type": plugin}


def check_loads(spec, model=None):
    """Loads with its defaults (the plugin's type alone) and with ``spec``; flags and
    components are set, and ``eval`` is finite and >= 0."""
    mi = _mi()
    for s in (_defaults(spec["type"], model), spec):
        bsdf = _load(s)
        assert int(bsdf.m_flags) != 0, f"{s}: no BSDF flags set"
        count = bsdf.component_count()
        assert count >= 1, f"{s}: no components"
        flags = 0
        for c in range(count):
            flags |= int(bsdf.flags(c))
        assert flags == int(bsdf.m_flags), (f"{s}: the components' flags {flags:#x} are "
                                            f"not the BSDF's {int(bsdf.m_flags):#x}")
        wi, wo = _pairs(256)
        value, pdf = _eval(bsdf, wi, wo)
        assert np.isfinite(value).all() and (value >= 0).all(), f"{s}: eval not finite >= 0"
        assert np.isfinite(pdf).all() and (pdf >= 0).all(), f"{s}: pdf not finite >= 0"
        # Mitsuba's C++ side reaches the traversed values (has_attribute): only Dr.Jit and
        # Mitsuba types work there, never a Python str
        for name in _traversed(bsdf):
            assert _first(bsdf.has_attribute(name)), f"{s}: has_attribute({name!r}) is false"
        assert not _first(bsdf.has_attribute("no_such_attribute")), \
            f"{s}: has_attribute is true for a name it does not have"
    return mi


def _traversed(bsdf):
    """``{name: (value, flags)}`` of a BSDF's traversed parameters, a texture's
    ``name.value`` as ``name``."""
    mi = _mi()
    params = mi.traverse(bsdf)
    out = {}
    for key in params.keys():
        name = key[:-len(".value")] if key.endswith(".value") else key
        out[name] = (params[key], params.flags(key))
    return out


def _first(value):
    a = np.asarray(value, dtype=np.float64).ravel()
    return float(a[0]) if a.size else float("nan")


def _main_parameters(model):
    return [p for p in model.parameters if not p.instead_of]


def check_registry(spec, model):
    """The plugin's traversed parameters at its defaults are the registry's (names,
    defaults), its ranges are the registry's (ends accepted, beyond refused naming the
    parameter), and each ``instead_of`` parameter replaces the one it names."""
    mi = _mi()
    plugin = spec["type"]
    base = _defaults(plugin, model)
    seen = _traversed(_load(base))
    want = [p.name for p in _main_parameters(model) if p.kind != "file"]
    assert sorted(seen) == sorted(want), (f"{plugin}: traversed {sorted(seen)}, the "
                                          f"registry declares {sorted(want)} (files are "
                                          f"not traversed)")
    bsdf = _load(base)
    for p in _main_parameters(model):
        if p.kind == "file":
            _refused(plugin, p.name, "no-such-file.binary", base)
            continue
        value = seen[p.name][0]
        if p.kind in ("float", "color") and isinstance(p.default, (int, float)):
            got = _first(value)
            assert math.isclose(got, float(p.default), rel_tol=1e-6, abs_tol=1e-7), \
                f"{plugin}: default {p.name} = {got}, the registry says {p.default}"
        elif p.kind == "string":
            assert getattr(bsdf, f"m_{p.name}", p.default) == p.default, \
                f"{plugin}: default {p.name} is not the registry's {p.default!r}"
            assert _first(value) == p.choices.index(p.default), \
                f"{plugin}: traversed code of {p.name} is not the default's index"
            assert seen[p.name][1] & mi.ParamFlags.ReadOnly, \
                f"{plugin}: {p.name} selects a code path but is not read-only"
            _refused(plugin, p.name, "no-such-choice", base)
    for p in model.parameters:
        if p.kind == "float":
            for end in (p.low, p.high):
                if end is not None:
                    _load({**base, p.name: float(end)})       # the ends load
            if p.low is not None:
                _refused(plugin, p.name, p.low - max(1.0, abs(p.low)) if p.low > 0 else -1.0,
                         base)
            if p.high is not None and p.high < 1e38:
                _refused(plugin, p.name, p.high * 2 + 1, base)
            _refused(plugin, p.name, float("nan"), base)
        elif p.kind == "color" and p.low is not None:
            _refused(plugin, p.name, p.low - 0.5, base)
        if p.instead_of:
            names = _traversed(_load({**base, p.name: _inside(p)}))
            assert p.name in names and p.instead_of not in names, \
                (f"{plugin}: given {p.name}, traversed {sorted(names)} (want {p.name} in "
                 f"place of {p.instead_of})")
    return mi


def _inside(p):
    """A value strictly inside a float parameter's range (its default if it is)."""
    return float(p.default) if p.default is not None else float(p.low or 0.0)


def _refused(plugin, name, value, base=None):
    try:
        _load({**(base or {"type": plugin}), name: value})
    except Exception as exc:          # the plugin's own error, or Mitsuba's
        assert name in str(exc), f"{plugin}: refusing {name}={value!r} did not name it: {exc}"
        return
    raise AssertionError(f"{plugin}: {name}={value!r} loaded; it is outside the range")


def _float_keys(bsdf):
    """The differentiable traversed keys holding one float."""
    mi = _mi()
    params = mi.traverse(bsdf)
    out = []
    for key in params.keys():
        flags = params.flags(key)
        if flags & mi.ParamFlags.ReadOnly or flags & mi.ParamFlags.NonDifferentiable:
            continue
        value = params[key]
        if np.asarray(value).size == 1:
            out.append(key)
    return out


def check_bad_updates(spec, model=None):
    """A value outside its range set through ``mi.traverse`` (below the registry's low
    end, or NaN without an entry) is refused by ``params.update()``; the previous value
    stays, and the BSDF evaluates as before."""
    mi = _mi()
    bsdf = _load(spec)
    wi, wo = _pairs(256)
    before, _ = _eval(bsdf, wi, wo)
    params = mi.traverse(bsdf)
    for key in _float_keys(bsdf):
        name = key[:-len(".value")] if key.endswith(".value") else key
        bad = float("nan")
        if model is not None:
            try:
                low = model.parameter(name).low
            except KeyError:
                low = None
            if low is not None:
                bad = low - max(1.0, abs(low)) if low > 0 else -1.0
        kept = _first(params[key])
        params[key] = type(params[key])(bad)
        try:
            params.update()
        except Exception:
            pass
        else:
            raise AssertionError(f"{spec['type']}: params.update() accepted {key} = {bad}")
        now = _first(mi.traverse(bsdf)[key])
        assert now == kept, f"{spec['type']}: after a refused {key} = {bad}, {key} = {now} " \
                            f"(was {kept})"
        params = mi.traverse(bsdf)
    after, _ = _eval(bsdf, wi, wo)
    assert np.array_equal(before, after), f"{spec['type']}: eval changed after refused updates"
    return mi


def check_updates(spec, model=None):
    """A float parameter changed through ``mi.traverse`` (5-15 % up, a value no earlier
    run used, or down at the top of its range) changes ``eval`` and compiles no new
    kernel (the parameter is opaque, not a literal baked into the kernel); the value set
    is the value traversed."""
    import drjit as dr
    mi = _mi()
    if _scalar_variant():
        return mi
    bsdf = _load(spec)
    wi, wo = _pairs(512)
    si, w = _interaction(wi), _vec(wo)
    ctx = mi.BSDFContext()

    def run():
        value = bsdf.eval(ctx, si, w)
        dr.eval(value)
        return _np(value)
    before = run()
    for key in _float_keys(bsdf):
        params = mi.traverse(bsdf)
        x0 = _first(params[key])
        # a value no earlier run used: a literal baked into a kernel would then miss the
        # kernel cache, which persists on disk across processes
        step = 0.05 + 0.1 * np.random.default_rng().random()
        x1 = x0 * (1 + step) if x0 else step
        try:                               # at the top of its range: down instead
            params[key] = type(params[key])(x1)
            params.update()
        except Exception:
            x1 = x0 * (1 - step)
        params = mi.traverse(bsdf)
        params[key] = type(params[key])(x0)
        params.update()
        run()
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        try:
            dr.kernel_history()
            params[key] = type(params[key])(x1)
            params.update()
            after = run()
            jit = [h for h in dr.kernel_history() if h["type"] == dr.KernelType.JIT]
        finally:
            dr.set_flag(dr.JitFlag.KernelHistory, False)
        assert _first(mi.traverse(bsdf)[key]) == np.float32(x1), f"{key} not stored"
        assert not np.array_equal(after, before), f"{spec['type']}: {key} = {x1} left eval alone"
        assert all(h.get("cache_hit", 0) for h in jit), \
            f"{spec['type']}: changing {key} compiled a new kernel (store it opaque)"
        params = mi.traverse(bsdf)
        params[key] = type(params[key])(x0)
        params.update()
        before = run()
    return mi


def _sample(bsdf, n, mode, seed=3, component=None):
    """(bs, weight, si) of ``n`` samples at random wi (vectorised variants only)."""
    import drjit as dr
    mi = _mi()
    rng = np.random.default_rng(seed)
    wi, _ = _directions(n, seed=seed)
    ctx = mi.BSDFContext(mode)
    if component is not None:
        ctx.component = component
    si = _interaction(wi)
    u1 = mi.Float(rng.random(n).astype(np.float32))
    u2 = mi.Point2f(mi.Float(rng.random(n).astype(np.float32)),
                    mi.Float(rng.random(n).astype(np.float32)))
    bs, weight = bsdf.sample(ctx, si, u1, u2)
    dr.eval(bs, weight)
    return ctx, si, bs, weight


def check_weights(spec, model=None):
    """sample()'s weight equals eval/pdf at the sampled direction, in radiance and
    importance transport (relative 1e-3 where the pdf is not tiny)."""
    mi = _mi()
    bsdf = _load(spec)
    for mode in (mi.TransportMode.Radiance, mi.TransportMode.Importance):
        ctx, si, bs, weight = _sample(bsdf, _N, mode)
        value, pdf = bsdf.eval_pdf(ctx, si, bs.wo)
        w, v, p = _np(weight), _np(value), _np(pdf)[0]
        ok = (p > 1e-3) & (_np(bs.pdf)[0] > 1e-3)
        assert ok.any(), f"{spec['type']}: no sample with a pdf above 1e-3"
        want = v[:, ok] / p[ok]
        err = np.abs(w[:, ok] - want) / np.maximum(np.abs(want), 1e-3)
        assert err.max() < 1e-3, (f"{spec['type']} ({mode}): weight differs from eval/pdf "
                                  f"by {err.max():.3g} (relative)")
        assert np.allclose(_np(bs.pdf)[0][ok], p[ok], rtol=1e-3), \
            f"{spec['type']} ({mode}): the sample's pdf differs from pdf()"
    return mi


def check_labels(spec, model=None):
    """Each sample's component has flags that contain its sampled type; with the
    context restricted to component c, every sample that carries weight is c's."""
    mi = _mi()
    bsdf = _load(spec)
    count = bsdf.component_count()
    _, _, bs, weight = _sample(bsdf, _N, mi.TransportMode.Radiance)
    comp = _np(bs.sampled_component, _N)[0].astype(int)
    kind = _np(bs.sampled_type, _N)[0].astype(int)
    live = _np(weight, _N).max(axis=0) > 0
    for c in range(count):
        mine = live & (comp == c)
        flags = int(bsdf.flags(c))
        assert ((kind[mine] & ~flags) == 0).all(), \
            f"{spec['type']}: samples of component {c} carry a type outside its flags"
    assert ((comp[live] >= 0) & (comp[live] < count)).all(), "component index out of range"
    if count > 1:
        wi, wo = _pairs(1024)
        whole, _ = _eval(bsdf, wi, wo)
        parts = 0.0
        for c in range(count):
            ctx = mi.BSDFContext()
            ctx.component = c
            parts = parts + _eval(bsdf, wi, wo, ctx)[0]
        err = np.abs(parts - whole).max() / max(np.abs(whole).max(), 1e-12)
        assert err < 1e-5, (f"{spec['type']}: the components' evals (ctx.component = c) do "
                            f"not add up to the whole eval (relative {err:.3g})")
        for c in range(count):
            _, _, bs, weight = _sample(bsdf, _N, mi.TransportMode.Radiance, component=c)
            live = _np(weight, _N).max(axis=0) > 0
            got = _np(bs.sampled_component, _N)[0].astype(int)[live]
            assert (got == c).all(), (f"{spec['type']}: with ctx.component = {c}, samples "
                                      f"labelled {sorted(set(got.tolist()))}")
    return mi


def _extreme_specs(spec, model):
    """spec at the ends of each float parameter's range and sweep."""
    out = [dict(spec)]
    params = model.parameters if model else ()
    replaced = {p.instead_of for p in params if p.instead_of and p.name in spec}
    for p in params:
        if p.kind != "float" or p.name in replaced or (p.instead_of and p.name not in spec):
            continue
        ends = {v for v in (p.low, p.high, *(p.sweep[:1] + p.sweep[-1:])) if v is not None}
        for v in sorted(ends):
            out.append({**spec, p.name: float(min(v, 3.4e38))})
    return out


def _verdict(name, bsdf, **kw):
    rec = CHECKS[name](bsdf, **kw)
    return rec.verdict, rec.summary


def check_extremes(spec, model=None):
    """brdfkit's ``finite`` check (NaN, Inf, negative on adversarial queries) passes at
    the defaults and at the ends of every float parameter's range and sweep."""
    for s in _extreme_specs(spec, model):
        verdict, summary = _verdict("finite", _load(s))
        assert verdict != "fail", f"{s}: {summary}"


def check_reciprocity(spec, model=None):
    """brdfkit's ``reciprocity`` check passes."""
    verdict, summary = _verdict("reciprocity", _load(spec))
    assert verdict != "fail", f"{spec}: {summary}"


def check_laws(spec, model=None, seed=0):
    """brdfkit's ``energy`` and ``sampling`` checks pass at ``spec``."""
    for name in ("energy", "sampling"):
        verdict, summary = _verdict(name, _load(spec), seed=seed)
        assert verdict != "fail", f"{spec}: {name}: {summary}"


def check_variant(spec, variant, plugin_records=()):
    """In ``variant`` (which must run here): loads, evaluates and samples finitely.
    Restores the variant it found."""
    import mitsuba as mi

    from .plugins import ensure_variant
    old = mi.variant()
    try:
        ensure_variant(variant, plugin_records)
        bsdf = _load(spec)
        wi, wo = _pairs(256)
        value, pdf = _eval(bsdf, wi, wo)
        assert np.isfinite(value).all() and np.isfinite(pdf).all(), \
            f"{spec['type']} in {variant}: eval/pdf not finite"
        assert (value > 0).any(), f"{spec['type']} in {variant}: eval is 0 everywhere"
        if not _scalar_variant():
            _, _, bs, weight = _sample(bsdf, 1024, mi.TransportMode.Radiance)
            assert np.isfinite(_np(weight)).all(), f"{spec['type']} in {variant}: weights"
        else:
            si = mi.SurfaceInteraction3f()
            si.wi = mi.Vector3f(0.3, 0.2, float(np.sqrt(1 - 0.13)))
            bs, weight = bsdf.sample(mi.BSDFContext(), si, 0.4, mi.Point2f(0.3, 0.6))
            assert np.isfinite(np.asarray(weight)).all(), f"{spec['type']} in {variant}"
    finally:
        if old and old != mi.variant():
            ensure_variant(old, plugin_records)


def check_gradients(spec, model=None, rtol=GRADIENT_RTOL):
    """For every differentiable float parameter: the derivative of sum(f cos) over fixed
    directions by AD equals the central finite difference (relative ``rtol``, step
    1e-2 of the value)."""
    import drjit as dr
    mi = _mi()
    if not dr.is_diff_v(mi.Float):
        raise AssertionError(f"{mi.variant()} is not differentiable: use an *_ad_* variant")
    bsdf = _load(spec)
    wi, wo = _directions(2048, seed=11)
    si, w = _interaction(wi), _vec(wo)
    ctx = mi.BSDFContext()
    for key in _float_keys(bsdf):
        params = mi.traverse(bsdf)
        x0 = _first(params[key])

        def total(x, grad=False):
            params[key] = type(params[key])(x)
            if grad:
                dr.enable_grad(params[key])
            params.update()
            value = bsdf.eval(ctx, si, w)
            return dr.sum(dr.sum(value) if hasattr(value, "__len__") else value)

        out = total(x0, grad=True)
        dr.backward(out, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)
        ad = float(dr.grad(params[key])[0])
        step = 1e-2 * max(abs(x0), 1e-2)
        ends = []
        for x in (x0 + step, max(x0 - step, 0.0) if x0 >= 0 else x0 - step):
            try:                            # an end outside the range: one-sided there
                ends.append((x, _first(total(x))))
            except Exception:
                ends.append((x0, _first(out)))
        (hi, f_hi), (lo, f_lo) = ends
        fd = (f_hi - f_lo) / (hi - lo)
        total(x0)
        scale = max(abs(fd), abs(ad), 1e-6 * abs(_first(out)) + 1e-12)
        assert abs(ad - fd) <= rtol * scale, (f"{spec['type']}: d/d{key} by AD {ad:.6g}, "
                                              f"by finite differences {fd:.6g}")


#: The laws in the order the suite runs them.
LAWS = ("loads", "registry", "bad_updates", "updates", "weights", "labels", "extremes",
        "reciprocity", "laws", "variants", "gradients")


def suite(bsdf, plugin=None, model=None, variants=VARIANTS, skip=(), reciprocal=True,
          name=None):
    """A pytest test class running the contract on a BSDF plugin.

    Parameters
    ----------
    bsdf : str or dict
        The plugin's type (``"my_bsdf"``) or a ``mi.load_dict`` dict with parameters.
    plugin : str, optional
        The Python file that registers it (run in every variant, as ``--import`` does;
        a relative path is relative to the working directory).
    model : str or Model, optional
        Its registry entry (a name of :mod:`brdfkit.models`, or a Model): adds the
        registry law; by default the entry whose plugin is ``bsdf``'s type, if any.
    variants : tuple of str
        The variants to try; one that cannot run here is skipped, not failed.
    skip : tuple of str
        Laws (:data:`LAWS`) not to run, e.g. ``("reciprocity",)``.
    reciprocal : bool
        False for a BSDF that is not reciprocal by design (skips that law).

    Returns a class named ``Test<Name>Contract``: assign it to a name starting with
    ``Test`` in a test module and pytest collects its tests.
    """
    import pytest

    spec = {"type": bsdf} if isinstance(bsdf, str) else dict(bsdf)
    if "type" not in spec:
        raise ParameterError("bsdf", bsdf, "a plugin name or a dict with a \"type\"")
    skip = set(skip) | (set() if reciprocal else {"reciprocity"})
    unknown = skip - set(LAWS)
    if unknown:
        raise ParameterError("skip", sorted(unknown)[0], "one of " + ", ".join(LAWS))

    def entry():
        if isinstance(model, models.Model):
            return model
        if model is not None:
            return models.get(model)
        return models.model_of(spec)

    kind = spec["type"]
    if variants is VARIANTS and entry() is not None and entry().variants:
        variants = tuple(v for v in VARIANTS if v in entry().variants)
    if len(spec) == 1 and entry() is not None and entry().example is not None:
        example = entry().example          # a plugin that needs a file: the entry's
        spec = None                        # example, written when the first test runs

    def the_spec():
        return spec if spec is not None else example()

    def records():
        from .plugins import plugin_record
        return [plugin_record(plugin)] if plugin else []

    def setup(variant="llvm_ad_rgb"):
        from .plugins import ensure_variant
        from .variant import EnvironmentProblem
        try:
            ensure_variant(variant, records())
        except EnvironmentProblem as exc:
            pytest.skip(f"{variant} cannot run here: {str(exc).splitlines()[0]}")

    def law(fn, needs_model=False, **kw):
        def test(self):
            setup()
            m = entry()
            if needs_model and m is None:
                pytest.skip(f"{the_spec()['type']} has no registry entry (pass model=...)")
            fn(the_spec(), m, **kw) if not needs_model else fn(the_spec(), m)
        test.__doc__ = fn.__doc__
        return test

    body = {
        "test_loads": law(check_loads),
        "test_registry": law(check_registry, needs_model=True),
        "test_bad_updates": law(check_bad_updates),
        "test_updates": law(check_updates),
        "test_weights": law(check_weights),
        "test_labels": law(check_labels),
        "test_extremes": law(check_extremes),
        "test_reciprocity": law(check_reciprocity),
        "test_laws": law(check_laws),
        "test_gradients": law(check_gradients),
    }

    @pytest.mark.parametrize("variant", list(variants))
    def test_variants(self, variant):
        setup(variant)
        check_variant(the_spec(), variant, records())
    test_variants.__doc__ = check_variant.__doc__
    body["test_variants"] = test_variants
    for law_name in skip:
        body.pop(f"test_{law_name}", None)
    label = name or "".join(w.capitalize() for w in str(kind).split("_"))
    cls = type(f"Test{label}Contract", (), body)
    return pytest.mark.bsdf_contract(cls)

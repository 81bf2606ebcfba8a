"""The plugins' base classes: what every brdfkit BSDF shares, declared once.

:func:`bsdf_base` is a plugin's parameters as tables, read at load time, checked at
load and after every ``params.update()`` (rolled back when a check fails),
traversed and printed the same way:

* ``_TEXTURES``: name -> (attribute, default) of reflectance textures;
* ``_FLOATS``: name -> :class:`FloatParam` (attribute, default, check), stored
  opaque (:func:`~._common.stored_float`, differentiable; changing one recompiles
  no kernel);
* ``_CHOICES``: name -> (allowed names, default), fixed at load time, traversed as
  read-only integer codes (the C++ traversal takes no ``str``), by name as
  ``self.m_<name>`` and in ``str(bsdf)``.

``eval``, ``pdf`` and ``eval_pdf`` derive from the plugin's one helper
``_eval_pdf(ctx, si, wo, active) -> (f cos, pdf)``.  On that base:

* :func:`hemisphere_base` (Lambert, Oren-Nayar): one diffuse component with a
  ``reflectance``, ``cosine`` or ``uniform`` sampling; a plugin gives only
  ``_shape`` (f cos(theta_o) pi / reflectance).
* :func:`lobe_base` (Phong, Blinn-Phong, Ward, Ashikhmin-Shirley, Cook-Torrance): a
  diffuse term plus one glossy lobe, kd and ks textures, ``mixture`` sampling (the
  cosine warp or the lobe, in proportion to the two terms' albedos at normal
  incidence, the channel means at the hit point), ``cosine`` and ``uniform``, the
  component labels and the kd + ks > 1 warning.  A plugin gives its lobe
  (``_lobe``: the specular f cos(theta_o) and the lobe's density; ``_sample_lobe``)
  and, where it differs from kd/pi, its diffuse term.

(nanobind types take one base, so these are per-variant base classes, not mixins.)
The lobe objects themselves (cos^n, Beckmann, Ashikhmin-Shirley) are in
:mod:`._lobes`.
"""

from collections import namedtuple

import drjit as dr
import mitsuba as mi

from ._common import (PluginParameterError, _jit, _keep, channel_mean, check_range, choice,
                      describe_range, get_reflectance, glossy_label, hemisphere_direction,
                      hemisphere_pdf, restore, sample_record, scalar_of, snapshot, stored_code,
                      stored_float, texture_range, value_of, warn_energy)

class FloatParam(namedtuple("FloatParam", "attr default check check_named")):
    """A float parameter: its attribute, its default and ``check(plugin, value) ->
    float`` (raises :class:`PluginParameterError`); ``check_named(name)`` gives the same
    check for a parameter of another name (an anisotropic pair's)."""

    def __new__(cls, attr, default, check, check_named=None):
        return super().__new__(cls, attr, default, check, check_named)

_BASES = {}


def _per_variant(key, build):
    variant = (key, mi.variant())
    if variant not in _BASES:
        _BASES[variant] = build()
    return _BASES[variant]


def bsdf_base():
    """The current variant's ``mi.BSDF`` with the declared-parameter machinery."""
    return _per_variant("bsdf", _build_bsdf_base)


def _build_bsdf_base():
    class EvalPdfBSDF(mi.BSDF):
        _PLUGIN, _TEXTURES, _FLOATS, _CHOICES = "", {}, {}, {}

        def __init__(self, props):
            super().__init__(props)
            self._load(props)
            self.m_components = self._components()
            self.m_flags = self.m_components[0]
            for c in self.m_components[1:]:
                self.m_flags = self.m_flags | c
            self._settle(load=True)

        def _load(self, props):
            """Read every declared parameter from ``props`` (checks come in _settle)."""
            for name, (allowed, default) in self._CHOICES.items():
                value = choice(props, self._PLUGIN, name, allowed, default)
                setattr(self, f"m_{name}", value)
                setattr(self, f"m_{name}_code", stored_code(allowed.index(value)))
            for name, (attr, default) in self._TEXTURES.items():
                setattr(self, attr, get_reflectance(props, self._PLUGIN, name, default))
            for name, p in self._FLOATS.items():
                setattr(self, p.attr, stored_float(p.check(self._PLUGIN,
                                                           props.get(name, p.default))))

        @property
        def sampling(self):
            """The sampling strategy's name (``mi.traverse`` holds its index)."""
            return self.m_sampling

        @property
        def form(self):
            """The form's name (``mi.traverse`` holds its index)."""
            return self.m_form

        def _check(self, values):
            """Raise for a bad parameter; return the warnings to issue."""
            for name in self._TEXTURES:
                check_range(self._PLUGIN, name, *values[name])
            for name, p in self._FLOATS.items():
                p.check(self._PLUGIN, values[name])
            return self._energy(values)

        def _energy(self, values):
            """The energy warnings of accepted values (none unless a plugin says)."""
            return []

        def _float(self, name):
            """The Float to compute with of the float parameter ``name``."""
            return value_of(getattr(self, self._FLOATS[name].attr))

        # -- eval / pdf from one helper ------------------------------------------------

        def eval(self, ctx, si, wo, active=True):
            return self._eval_pdf(ctx, si, mi.Vector3f(wo), active)[0]

        def pdf(self, ctx, si, wo, active=True):
            return self._eval_pdf(ctx, si, mi.Vector3f(wo), active)[1]

        def eval_pdf(self, ctx, si, wo, active=True):
            return self._eval_pdf(ctx, si, mi.Vector3f(wo), active)

        def traverse(self, callback):
            for name, (attr, _) in self._TEXTURES.items():
                callback.put(name, getattr(self, attr), mi.ParamFlags.Differentiable)
            for name, p in self._FLOATS.items():
                callback.put(name, getattr(self, p.attr), mi.ParamFlags.Differentiable)
            # choices select code paths: read-only codes (load a new BSDF to change them)
            fixed = mi.ParamFlags.ReadOnly | mi.ParamFlags.NonDifferentiable
            for name in self._CHOICES:
                callback.put(name, getattr(self, f"m_{name}_code"), fixed)

        def to_string(self):
            lines = [f"{name} = {getattr(self, 'm_' + name)}" for name in self._CHOICES]
            lines += [f"{name} = {self._float(name)}" for name in self._FLOATS]
            lines += [f"{name} = {getattr(self, attr)}"
                      for name, (attr, _) in self._TEXTURES.items()]
            return f"{type(self).__name__}[\n  " + ",\n  ".join(lines) + "\n]"

        # -- checked, rolled-back updates ------------------------------------------

        def parameters_changed(self, keys=[]):
            names = [k for k in {**self._TEXTURES, **self._FLOATS} if k in keys]
            self._settle(names if keys else None)

        def _settle(self, names=None, load=False):
            """Check the parameters ``names`` (default: all) as now stored, with the
            others as last accepted.  If ``_check`` raises, restore every one of
            ``names`` and raise naming the value kept; else warn what ``_check``
            returned and remember the values."""
            names = list({**self._TEXTURES, **self._FLOATS}) if names is None else names
            if not names:
                return
            fresh = {n: texture_range(getattr(self, a)) for n, (a, _) in self._TEXTURES.items()
                     if n in names}
            fresh.update({n: scalar_of(getattr(self, p.attr)) for n, p in self._FLOATS.items()
                          if n in names})
            values = {**getattr(self, "_accepted", {}), **fresh}
            try:
                messages = self._check(values)
            except PluginParameterError as exc:
                if load:
                    raise
                for n in names:
                    self._roll_back(n)
                raise PluginParameterError(exc.plugin, exc.name, exc.value, exc.allowed,
                                           kept=self._kept(exc.name)) from None
            for message in messages:
                warn_energy(self._PLUGIN, message)
            self._accepted = values
            self._saved = getattr(self, "_saved", {})
            for n in names:
                if n in self._TEXTURES:
                    self._saved[n] = snapshot(getattr(self, self._TEXTURES[n][0]))
                else:
                    self._saved[n] = _keep(getattr(self, self._FLOATS[n].attr))
            self._make_opaque()

        def _roll_back(self, name):
            if name in self._TEXTURES:
                restore(getattr(self, self._TEXTURES[name][0]), self._saved[name])
            else:
                mi.set_property(getattr(self, self._FLOATS[name].attr), self._saved[name])
                self._make_opaque()

        def _make_opaque(self):
            # A value set through mi.traverse arrives as a literal; keep it a
            # variable so that the kernels need not be compiled again.
            if _jit():
                for p in self._FLOATS.values():
                    dr.make_opaque(getattr(self, p.attr))

        def _kept(self, name):
            value = self._accepted[name]
            return value if name in self._FLOATS else describe_range(*value)

    return EvalPdfBSDF


_DIFFUSE = "DiffuseReflection"


def _front(kind):
    return getattr(mi.BSDFFlags, kind) | mi.BSDFFlags.FrontSide


def hemisphere_base():
    """The current variant's base of one-component diffuse BSDFs (see the module
    docstring)."""
    return _per_variant("hemisphere", _build_hemisphere_base)


def _build_hemisphere_base():
    class HemisphereBSDF(bsdf_base()):
        _TEXTURES = {"reflectance": ("m_reflectance", 0.5)}
        _CHOICES = {"sampling": (("cosine", "uniform"), "cosine")}

        def _components(self):
            return [_front(_DIFFUSE)]

        def _shape(self, si, wo, cos_i, cos_o, active):
            """f cos(theta_o) pi / reflectance: cos(theta_o) for Lambert."""
            return cos_o

        def _eval_pdf(self, ctx, si, wo, active):
            cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
            active = active & (cos_i > 0) & (cos_o > 0)
            if not ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0):
                active = active & False
            value = (self.m_reflectance.eval(si, active) * dr.inv_pi *
                     self._shape(si, wo, cos_i, cos_o, active))
            pdf = hemisphere_pdf(self.m_sampling, wo)
            return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

        def sample(self, ctx, si, sample1, sample2, active=True):
            sample2 = mi.Point2f(sample2)            # as Mitsuba's bindings accept lists
            wo = hemisphere_direction(self.m_sampling, sample2)
            return sample_record(wo, *self._eval_pdf(ctx, si, wo, active))

        def eval_diffuse_reflectance(self, si, active=True):
            return self.m_reflectance.eval(si, active)

    return HemisphereBSDF


def lobe_base():
    """The current variant's base of diffuse-plus-lobe BSDFs (see the module docstring)."""
    return _per_variant("lobe", _build_lobe_base)


def _build_lobe_base():
    class DiffuseLobeBSDF(bsdf_base()):
        _TEXTURES = {"diffuse_reflectance": ("m_kd", 0.5), "specular_reflectance": ("m_ks", 0.2)}
        _CHOICES = {"sampling": (("mixture", "cosine", "uniform"), "mixture")}
        #: What the kd + ks > 1 warning calls the BSDF (None: no warning).
        _ENERGY_SUBJECT = "the BSDF"

        #: (isotropic name, (u name, v name)) of a lobe with an anisotropic pair, e.g.
        #: ("alpha", ("alpha_u", "alpha_v")): given either of the pair, the plugin
        #: takes and traverses the pair (u along the local x axis, Mitsuba's
        #: ``sh_frame.s``), else the isotropic one; not both.
        _ANISOTROPIC = None

        def _components(self):
            return [_front(_DIFFUSE), _front("GlossyReflection")]

        def _load(self, props):
            self.m_anisotropic = False
            if self._ANISOTROPIC:
                iso, pair = self._ANISOTROPIC
                given = [n for n in pair if n in props]
                if given and iso in props:
                    raise PluginParameterError(self._PLUGIN, iso, props[iso],
                                               f"given alone, or {pair[0]} and {pair[1]} "
                                               f"instead (not both)")
                if given:
                    p = self._FLOATS[iso]
                    floats = {k: v for k, v in self._FLOATS.items() if k != iso}
                    for n, attr in zip(pair, ("m_u", "m_v")):
                        floats[n] = FloatParam(attr, p.default, p.check_named(n))
                    self._FLOATS = floats
                    self.m_anisotropic = True
            super()._load(props)

        def _pair(self):
            """The anisotropic pair (u, v) as Floats (the isotropic value twice)."""
            iso, pair = self._ANISOTROPIC
            if self.m_anisotropic:
                return self._float(pair[0]), self._float(pair[1])
            value = self._float(iso)
            return value, value

        def _energy(self, values):
            if self._ENERGY_SUBJECT is None:
                return []
            top = max(a + b for a, b in zip(values["diffuse_reflectance"][1],
                                            values["specular_reflectance"][1]))
            if top > 1 + 1e-6:                    # float32 rounding of kd + ks = 1 is fine
                return [f"diffuse_reflectance + specular_reflectance reaches {top:.6g} > 1 in "
                        f"some channel: {self._ENERGY_SUBJECT} then reflects more energy than "
                        f"it receives"]
            return []

        # -- what a lobe plugin gives ----------------------------------------------

        def _specular_albedo_factor(self):
            """The lobe's albedo per unit ks at normal incidence (lobe selection only)."""
            return 1.0

        def _diffuse(self, ctx, si, wo, kd, ks, cos_i, cos_o, active):
            """The diffuse term's f cos(theta_o): kd/pi cos(theta_o)."""
            return kd * (dr.inv_pi * cos_o)

        # _lobe(ctx, si, wo, ks, cos_i, cos_o, active) -> (specular f cos(theta_o), pdf)
        # _sample_lobe(si, sample2) -> wo

        # -- shared ----------------------------------------------------------------

        def _terms(self, ctx, si, active):
            """(kd, ks, probability of sampling the lobe), honouring ctx's components."""
            use_d = ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0)
            use_s = ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1)
            kd = self.m_kd.eval(si, active) if use_d else dr.zeros(mi.UnpolarizedSpectrum)
            ks = self.m_ks.eval(si, active) if use_s else dr.zeros(mi.UnpolarizedSpectrum)
            if self.m_sampling != "mixture" or not use_s:
                return kd, ks, mi.Float(0.0)
            if not use_d:
                return kd, ks, mi.Float(1.0)
            wd = channel_mean(kd)
            ws = channel_mean(ks) * self._specular_albedo_factor()
            return kd, ks, dr.select(wd + ws > 0, ws / (wd + ws), 0.5)

        def _eval_pdf(self, ctx, si, wo, active, terms=None):
            """(f cos(theta_o), pdf): the hemisphere masking every method shares."""
            cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
            active = active & (cos_i > 0) & (cos_o > 0)
            kd, ks, p_lobe = self._terms(ctx, si, active) if terms is None else terms
            if ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1):
                specular, lobe_pdf = self._lobe(ctx, si, wo, ks, cos_i, cos_o, active)
            else:      # not only ks = 0: a Fresnel-weighted lobe is not proportional to ks
                specular, lobe_pdf = dr.zeros(mi.UnpolarizedSpectrum), mi.Float(0.0)
            value = self._diffuse(ctx, si, wo, kd, ks, cos_i, cos_o, active) + specular
            if self.m_sampling == "uniform":
                pdf = mi.Float(dr.inv_two_pi)
            else:
                pdf = dr.lerp(mi.warp.square_to_cosine_hemisphere_pdf(wo), lobe_pdf, p_lobe)
            return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

        def sample(self, ctx, si, sample1, sample2, active=True):
            sample1, sample2 = mi.Float(sample1), mi.Point2f(sample2)   # lists, floats, ...
            terms = self._terms(ctx, si, active)
            choose_lobe = sample1 < terms[2]
            if self.m_sampling == "uniform":
                wo = mi.warp.square_to_uniform_hemisphere(sample2)
            else:
                wo = dr.select(choose_lobe, self._sample_lobe(si, sample2),
                               mi.warp.square_to_cosine_hemisphere(sample2))
            return sample_record(wo, *self._eval_pdf(ctx, si, wo, active, terms),
                                 glossy_label(ctx, choose_lobe))

        def eval_diffuse_reflectance(self, si, active=True):
            return self.m_kd.eval(si, active)

    return DiffuseLobeBSDF

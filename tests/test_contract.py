"""The contract suite (brdfkit/contract.py) over every brdfkit plugin, driven by the model
registry, and the proof that each of its laws flags a BSDF broken on that law alone.

Per-model test files keep the physics (known values, closed forms, quadratures)."""

import subprocess
import sys
import textwrap

import drjit as dr
import mitsuba as mi
import pytest

import mitsuba_plugins
from brdfkit import contract, models

import user_plugin

#: Registry models whose plugin is brdfkit's own, and a few non-default forms.
OWN = [m for m in models.models() if m.plugin in mitsuba_plugins.PLUGINS]
EXTRA = {"PhongLighting": ({"type": "phong", "form": "lighting"}, {"reciprocal": False}),
         "WardAniso": ({"type": "ward", "alpha_u": 0.05, "alpha_v": 0.3}, {}),
         "WardOriginal": ({"type": "ward", "form": "ward"}, {}),
         "AshikhminShirleyAniso": ({"type": "ashikhminshirley", "nu": 1000, "nv": 10}, {}),
         "OrenNayarPrime": ({"type": "orennayar", "sigma_prime": 1.0}, {})}

for _m in OWN:
    globals()[f"Test{_m.name.capitalize()}Contract"] = contract.suite(
        _m.plugin, model=_m, name=_m.name.capitalize())
for _label, (_spec, _kw) in EXTRA.items():
    globals()[f"Test{_label}Contract"] = contract.suite(_spec, name=_label, **_kw)


def test_every_plugin_module_has_a_registry_entry_and_a_suite():
    assert sorted(m.plugin for m in OWN) == sorted(mitsuba_plugins.PLUGINS)
    for m in OWN:
        assert f"Test{m.name.capitalize()}Contract" in globals()


# -- each law flags a BSDF broken on it alone -----------------------------------------

def _broken():
    """Plugins broken on one contract law each, built on brdfkit's own."""
    phong = mitsuba_plugins.plugin_class("phong")
    lambert = mitsuba_plugins.plugin_class("lambert")

    class AcceptsAnything(phong):
        """Refuses nothing after loading: a bad update is kept."""
        def _check(self, values):
            return [] if getattr(self, "_accepted", None) else super()._check(values)

    class MislabelledLobe(phong):
        """Every sample labelled diffuse, component 0 (weights right)."""
        def sample(self, ctx, si, sample1, sample2, active=True):
            bs, w = super().sample(ctx, si, sample1, sample2, active)
            bs.sampled_component = mi.UInt32(0)
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            return bs, w

    class DetachedReflectance(lambert):
        """eval detaches the reflectance: no gradient reaches it."""
        def _shape(self, si, wo, cos_i, cos_o, active):
            return cos_o

        def _eval_pdf(self, ctx, si, wo, active):
            value, pdf = super()._eval_pdf(ctx, si, wo, active)
            return dr.detach(value), pdf

    class LiteralExponent(phong):
        """Keeps an updated exponent as a literal: every change compiles a new kernel."""
        def _make_opaque(self):
            pass

    class WrongDefault(lambert):
        """Its reflectance defaults to 0.6, the registry says 0.5."""
        _TEXTURES = {"reflectance": ("m_reflectance", 0.6)}

    return {"contract_accepts_anything": AcceptsAnything,
            "contract_mislabelled": MislabelledLobe,
            "contract_detached": DetachedReflectance,
            "contract_literal": LiteralExponent,
            "contract_wrong_default": WrongDefault}


@pytest.fixture
def broken():
    classes = _broken()
    for name, cls in classes.items():
        mi.register_bsdf(name, cls)
    return classes


@pytest.mark.parametrize("name, law, others", [
    ("contract_accepts_anything", contract.check_bad_updates,
     (contract.check_weights, contract.check_labels, contract.check_gradients)),
    ("contract_mislabelled", contract.check_labels,
     (contract.check_weights, contract.check_bad_updates, contract.check_gradients)),
    ("contract_detached", contract.check_gradients,
     (contract.check_weights, contract.check_labels, contract.check_bad_updates,
      contract.check_updates)),
    ("contract_literal", contract.check_updates,
     (contract.check_weights, contract.check_labels, contract.check_bad_updates,
      contract.check_gradients)),
])
def test_each_law_flags_its_own_fault_and_only_that(broken, name, law, others):
    spec = {"type": name}
    with pytest.raises(AssertionError):
        law(spec, None)
    for other in others:
        other(spec, None)


def test_the_registry_law_flags_a_default_that_disagrees(broken):
    with pytest.raises(AssertionError, match="default reflectance"):
        contract.check_registry({"type": "contract_wrong_default"}, models.get("lambert"))
    contract.check_registry({"type": "lambert"}, models.get("lambert"))


def test_the_registry_law_flags_a_range_the_plugin_does_not_enforce():
    entry = models.get("lambert")
    wider = models.Model(**{**entry.__dict__, "parameters": (
        models.Parameter("reflectance", "color", 0.5, "", low=0.0),
        models.Parameter("sampling", "string", "cosine", "", choices=("cosine", "uniform")),
        models.Parameter("sigma", "float", 0.3, "", low=0.0))})
    with pytest.raises(AssertionError, match="traversed"):
        contract.check_registry({"type": "lambert"}, wider)


def test_suite_refuses_an_unknown_law():
    from brdfkit.errors import ParameterError
    with pytest.raises(ParameterError, match="skip"):
        contract.suite("lambert", skip=("no_such_law",))


USER_PLUGIN = user_plugin.SOURCE

USER_TEST = '''
from brdfkit.contract import suite
TestHalfway = suite({"type": "halfway"}, plugin="halfway.py", variants=("llvm_ad_rgb",))
'''


@pytest.mark.slow
def test_a_user_runs_the_suite_on_their_plugin_with_one_line(tmp_path):
    """The pytest plugin as a user meets it: an installed brdfkit, a plugin file and a
    test file with one line, run by pytest in the user's folder."""
    (tmp_path / "halfway.py").write_text(USER_PLUGIN)
    (tmp_path / "test_halfway.py").write_text(textwrap.dedent(USER_TEST))
    run = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider",
                          "-m", "bsdf_contract", "test_halfway.py"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert "brdfkit contract suite: brdfkit" in out         # the plugin's header
    # loads, bad_updates, updates, weights, labels, extremes, reciprocity, laws,
    # gradients and one variant pass; the registry law is skipped (no entry)
    assert "10 passed, 1 skipped" in out, out

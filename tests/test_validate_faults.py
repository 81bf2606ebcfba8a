"""Every check flags the fault it is for, and only that one: a broken BSDF for
each law (tests/broken_bsdfs.py) and correct BSDFs over several seeds."""

import mitsuba as mi
import numpy as np
import pytest

import broken_bsdfs
from brdfkit.validate import CHECKS, validate

from test_plugins_laws import TEST_SIGNIFICANCE


@pytest.fixture(autouse=True)
def registered(llvm_rgb):
    broken_bsdfs.register()


@pytest.mark.parametrize("name", sorted(broken_bsdfs.EXPECTED_FAILURES))
@pytest.mark.parametrize("seed", [0, 1])
def test_each_broken_bsdf_is_flagged_by_the_right_checks_only(name, seed):
    results = validate(mi.load_dict({"type": name}), seed=seed,
                       significance=TEST_SIGNIFICANCE)
    failed = {k for k, r in results.items() if not r.passed}
    assert failed == broken_bsdfs.EXPECTED_FAILURES[name], \
        {k: r.summary for k, r in results.items()}


def test_fault_figures_point_at_the_fault():
    r = validate(mi.load_dict({"type": "broken_energy_gain"}))["energy"]
    assert r.figures["max_albedo"] == pytest.approx(1.3, rel=1e-4)
    r = validate(mi.load_dict({"type": "broken_nonreciprocal"}), checks=["reciprocity"])
    assert r["reciprocity"].figures["max_rel_error"] > 0.1
    r = validate(mi.load_dict({"type": "broken_pdf"}), checks=["sampling"])["sampling"]
    assert min(r.figures["p_values"]) < 1e-10
    assert all(a["pdf_mismatch_fraction"] > 0.5 for a in r.figures["per_angle"])
    assert all(a["weight_mismatch_fraction"] == 0 for a in r.figures["per_angle"])
    r = validate(mi.load_dict({"type": "broken_weight"}), checks=["sampling", "energy"])
    assert all(a["weight_mismatch_fraction"] > 0.99 for a in r["sampling"].figures["per_angle"])
    mc = np.array(r["energy"].figures["channels"]["monte_carlo"])
    assert np.allclose(mc, 0.55, rtol=1e-4)     # 1.1 x the true albedo 0.5
    r = validate(mi.load_dict({"type": "broken_nan_grazing"}), checks=["finite"])["finite"]
    assert r.figures["bad_count"] > 0 and "grazing" in r.figures["first_bad"]["case"]


CORRECT = [
    {"type": "lambert", "reflectance": 0.8},
    {"type": "phong", "exponent": 1},
    {"type": "phong", "exponent": 40},
    {"type": "phong", "exponent": 1000, "diffuse_reflectance": 0.2, "specular_reflectance": 0.7},
    {"type": "phong", "exponent": 1e4, "diffuse_reflectance": 0.0, "specular_reflectance": 1.0},
    {"type": "phong", "form": "brdf", "exponent": 5},
    {"type": "phong", "form": "brdf", "exponent": 500},
    {"type": "diffuse"},
    {"type": "roughplastic", "distribution": "ggx", "alpha": 0.1},
    {"type": "roughplastic", "distribution": "ggx", "alpha": 0.3, "nonlinear": True},
] + [{"type": "roughconductor", "distribution": d, "alpha": a, "material": "none",
      **({"sample_visible": False} if d == "beckmann" else {})}
     for d in ("ggx", "beckmann") for a in (0.05, 0.2, 1.0)]


@pytest.mark.parametrize("spec", CORRECT, ids=lambda s: "-".join(str(v) for v in s.values()))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_correct_bsdfs_pass_every_check(spec, seed):
    results = validate(mi.load_dict(spec), seed=seed, significance=TEST_SIGNIFICANCE)
    assert all(r.passed for r in results.values()), \
        {k: r.summary for k, r in results.items() if not r.passed}

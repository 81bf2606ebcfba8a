"""Every check flags the fault it is for, and only that one: a broken BSDF for
each law (tests/broken_bsdfs.py) and correct BSDFs over several seeds."""

import mitsuba as mi
import numpy as np
import pytest

import broken_bsdfs
from brdfkit.validate import validate

from test_plugins_laws import TEST_SIGNIFICANCE


@pytest.fixture(autouse=True)
def registered(llvm_rgb):
    broken_bsdfs.register()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(broken_bsdfs.EXPECTED_FAILURES))
@pytest.mark.parametrize("seed", [0, 1])
def test_each_broken_bsdf_is_flagged_by_the_right_checks_only(name, seed):
    results = validate(mi.load_dict({"type": name}), seed=seed,
                       significance=TEST_SIGNIFICANCE)
    failed = {k for k, r in results.items() if not r.passed}
    assert failed == broken_bsdfs.EXPECTED_FAILURES[name], \
        {k: r.summary for k, r in results.items()}
    for k in broken_bsdfs.NON_FINITE_ONLY.get(name, ()):
        figures = results[k].figures
        assert (figures.get("non_finite_values") or figures.get("non_finite_pairs")) > 0
        assert "non-finite" in results[k].summary
        assert all(f["verdict"] != "fail" for f in figures["effects"]), figures["effects"]
    for k in failed - broken_bsdfs.NON_FINITE_ONLY.get(name, set()) - {"finite"}:
        assert any(f["verdict"] == "fail" for f in results[k].figures["effects"])


@pytest.mark.slow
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


def test_a_lobe_the_sampler_never_visits_is_found_by_the_quadrature():
    """broken_hidden_lobe: albedo 0.5 + 0.8 at normal incidence (the retro lobe is
    normalised to 0.8 there and lies within the hemisphere), while its sampler sees
    only the half away from wi: the Monte Carlo estimate misses the lobe."""
    r = validate(mi.load_dict({"type": "broken_hidden_lobe"}), checks=["energy"])["energy"]
    row = r.figures["albedo"][0]
    assert abs(row["quadrature"] - 1.3) <= row["quadrature_error"] + 1e-4
    assert row["monte_carlo"] < 1.0
    kinds = {f["kind"] for f in r.figures["effects"] if f["verdict"] == "fail"}
    assert kinds == {"excess", "disagreement"}
    at_45 = min(r.figures["albedo"], key=lambda a: abs(a["theta_deg"] - 45))
    assert at_45["lobes"] >= 2          # the diffuse lobe and the retro lobe


def test_transmission_that_gains_energy_is_flagged_with_reflectance_plus_transmittance():
    r = validate(mi.load_dict({"type": "broken_transmission_gain"}), checks=["energy"])["energy"]
    rows = r.figures["albedo"]
    assert r.figures["transmission"] and any(a["theta_deg"] > 90 for a in rows)
    for a in rows:                      # R + T = 0.5 + 0.7 from both sides
        assert abs(a["quadrature"] - 1.2) <= a["quadrature_error"] + 1e-5
        assert abs(a["monte_carlo"] - 1.2) <= 6 * a["stderr"] + 1e-5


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
] + [{"type": "roughconductor", "distribution": d, "alpha": a, "material": "none"}
     for d in ("ggx", "beckmann") for a in (0.05, 0.2, 1.0)]


@pytest.mark.slow
@pytest.mark.parametrize("spec", CORRECT, ids=lambda s: "-".join(str(v) for v in s.values()))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_correct_bsdfs_pass_every_check(spec, seed):
    results = validate(mi.load_dict(spec), seed=seed, significance=TEST_SIGNIFICANCE)
    assert all(r.passed for r in results.values()), \
        {k: r.summary for k, r in results.items() if not r.passed}


def test_a_negative_albedo_fails_energy_on_its_own_law():
    """Energy is a law about [0, 1]: albedo -0.5 is a failing 'negative' finding (it
    passed before, as 'max albedo -0.5000'), and assert_energy_conserving raises."""
    from brdfkit.testing import assert_energy_conserving
    bsdf = mi.load_dict({"type": "broken_negative_albedo"})
    r = validate(bsdf, checks=["energy"])["energy"]
    assert r.verdict == "fail" and "albedo < 0" in r.summary
    neg = [f for f in r.figures["effects"] if f["kind"] == "negative"]
    assert neg and all(f["significant"] and f["verdict"] == "fail" for f in neg)
    assert max(f["effect"] for f in neg) == pytest.approx(broken_bsdfs.R, rel=1e-3)
    with pytest.raises(AssertionError, match="albedo < 0"):
        assert_energy_conserving(bsdf)

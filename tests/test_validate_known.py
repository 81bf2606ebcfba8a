"""Known answers, and what the validator finds in Mitsuba 3.9.1's own BSDFs."""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from brdfkit.validate import energy, query, sampling, validate


def test_ggx_alpha_1_white_furnace_albedo_is_one_minus_ln2():
    """GGX, alpha = 1, F = 1, separable Smith masking, normal incidence:
    rho = 1 - ln 2 (Heitz 2014's closed form for this case)."""
    b = mi.load_dict({"type": "roughconductor", "distribution": "ggx", "alpha": 1.0,
                      "material": "none"})
    rec = energy.energy(b, angles=[0.0], samples=1 << 18)
    row = rec.figures["albedo"][0]
    assert abs(row["quadrature"] - (1 - math.log(2))) <= row["quadrature_error"] + 1e-5
    assert abs(row["monte_carlo"] - (1 - math.log(2))) <= 4 * row["stderr"]


def test_lambert_albedo_equals_reflectance_through_validate():
    rec = validate(mi.load_dict({"type": "lambert", "reflectance": 0.37}))
    albedo = [a["quadrature"] for a in rec["energy"].figures["albedo"]]
    assert np.allclose(albedo, 0.37, rtol=2e-5)


def test_normalized_phong_albedo_at_normal_incidence_through_validate():
    rec = validate(mi.load_dict({"type": "phong", "exponent": 100, "diffuse_reflectance": 0.25,
                                 "specular_reflectance": 0.5}), checks=["energy"])
    first = rec["energy"].figures["albedo"][0]
    assert first["theta_deg"] == 0
    assert abs(first["quadrature"] - 0.75) <= first["quadrature_error"] + 1e-5


def test_lighting_form_fails_reciprocity_and_at_grazing_light_energy():
    spec = {"type": "phong", "form": "lighting", "exponent": 1, "diffuse_reflectance": 0.2,
            "specular_reflectance": 0.8}
    rec = validate(mi.load_dict(spec), checks=["energy", "reciprocity"],
                   options={"energy": {"angles": [0, 45, 80, 89, 89.9]}})
    assert not rec["reciprocity"].passed
    rows = rec["energy"].figures["albedo"]
    assert not rec["energy"].passed
    gains = [r["gains_energy"] for r in rows]
    assert gains[:2] == [False, False] and gains[-2:] == [True, True]
    # at normal incidence: kd + ks 2/(n+2) (light along wi = normal)
    assert abs(rows[0]["quadrature"] - (0.2 + 0.8 * 2 / 3)) <= rows[0]["quadrature_error"] + 1e-5
    assert np.all(np.diff([r["quadrature"] for r in rows[1:]]) > 0)


def test_samples_below_the_horizon_with_zero_weight_are_not_a_pdf_mismatch():
    """Mitsuba's roughplastic reports pdf() > 0 below the horizon, where its sampler
    puts zero-weight samples: over the whole sphere its pdf integrates to more than
    the valid samples' mass, over the upper hemisphere it does not; the sampling
    check compares on the upper hemisphere and passes it."""
    b = mi.load_dict({"type": "roughplastic", "distribution": "ggx", "alpha": 0.1})
    gen = np.random.default_rng(0)
    n = 1 << 20
    z = 1 - 2 * gen.random(n)
    wo = query.spherical(np.arccos(z), 2 * np.pi * gen.random(n))
    _, pdf = query.eval_pdf(b, np.repeat(query.incident([80]), n, axis=0), wo)
    below = pdf[z < 0].sum() * 4 * np.pi / n
    assert below > 0.01
    assert sampling.sampling(b, angles=[80], seed=0).passed


def test_validation_needs_a_vectorised_variant():
    import brdfkit
    brdfkit.set_variant("scalar_rgb")
    with pytest.raises(brdfkit.EnvironmentProblem, match="vectorised"):
        validate(mi.load_dict({"type": "lambert"}))


def test_validate_rejects_bad_arguments():
    import brdfkit
    b = mi.load_dict({"type": "lambert"})
    with pytest.raises(brdfkit.ParameterError, match="checks"):
        validate(b, checks=["energy", "beauty"])
    with pytest.raises(brdfkit.ParameterError, match="significance"):
        validate(b, significance=1.5)


def test_quadrature_does_not_trust_the_sampler():
    """Uniform-sampled Phong, n = 1e5: the sampler almost never visits the lobe, so
    at 4096 samples the Monte Carlo albedo is about kd; the quadrature of eval alone
    gets kd + ks at normal incidence whatever the sample count, and the check fails
    on the disagreement."""
    spec = {"type": "phong", "exponent": 1e5, "sampling": "uniform",
            "diffuse_reflectance": 0.5, "specular_reflectance": 0.2}
    b = mi.load_dict(spec)
    rows = {}
    for samples in (4096, 1 << 16):
        rec = energy.energy(b, angles=[0.0, 45.0], samples=samples)
        rows[samples] = rec.figures["albedo"]
        first = rec.figures["albedo"][0]
        assert abs(first["quadrature"] - 0.7) <= first["quadrature_error"] + 1e-5
        # a sharp lobe inside the hemisphere: specular albedo ks cos(theta_i)
        at45 = rec.figures["albedo"][1]
        assert abs(at45["quadrature"] - (0.5 + 0.2 * math.cos(math.radians(45)))) <= \
            at45["quadrature_error"] + 2e-4
    for a, c in zip(rows[4096], rows[1 << 16]):
        assert abs(a["quadrature"] - c["quadrature"]) <= a["quadrature_error"] + \
            c["quadrature_error"]
    rec = energy.energy(b, samples=4096)
    assert rec.verdict == "fail" and "disagree" in rec.summary


@pytest.mark.slow
def test_quadrature_against_an_independent_quadrature():
    """A fine midpoint rule in (cos theta, phi) written here, on smooth lobes."""
    for spec in ({"type": "phong", "exponent": 20, "diffuse_reflectance": 0.3,
                  "specular_reflectance": 0.6},
                 {"type": "roughconductor", "distribution": "ggx", "alpha": 0.3,
                  "material": "none"},
                 {"type": "roughplastic", "distribution": "ggx", "alpha": 0.3}):
        b = mi.load_dict(spec)
        rec = energy.energy(b, angles=[0.0, 40.0, 75.0], samples=1 << 12)
        n = 1024
        z = (np.arange(n) + 0.5) / n
        phi = -np.pi + (np.arange(2 * n) + 0.5) * np.pi / n
        zz, pp = [a.ravel() for a in np.meshgrid(z, phi, indexing="ij")]
        r = np.sqrt(1 - zz ** 2)
        wo = np.stack([r * np.cos(pp), r * np.sin(pp), zz], -1)
        for row in rec.figures["albedo"]:
            wi = np.repeat(query.incident([row["theta_deg"]]), len(wo), axis=0)
            ref = query.evaluate(b, wi, wo, "importance").max(axis=0).sum() * (np.pi / n ** 2)
            assert abs(row["quadrature"] - ref) <= row["quadrature_error"] + 2e-4, (spec, row)


@pytest.mark.slow
def test_effect_sizes_make_warn_and_fail_and_tolerances_move_the_line():
    from brdfkit import testing
    beckmann = {"type": "roughconductor", "distribution": "beckmann", "alpha": 0.1,
                "material": "none"}
    rec = energy.energy(mi.load_dict(beckmann))
    assert rec.verdict == "warn" and rec.passed
    assert energy.energy(mi.load_dict(beckmann), tolerance=0.001).verdict == "fail"
    testing.assert_energy_conserving(beckmann)
    with pytest.raises(AssertionError, match="energy"):
        testing.assert_energy_conserving(beckmann, strict=True)
    gain = energy.energy(mi.load_dict({"type": "lambert", "reflectance": 1.003}))
    assert gain.verdict == "warn"                   # 0.3 % above 1: real, small
    gain = energy.energy(mi.load_dict({"type": "lambert", "reflectance": 1.05}))
    assert gain.verdict == "fail"
    with pytest.raises(brdfkit_errors().ParameterError, match="tolerance"):
        validate(mi.load_dict({"type": "lambert"}), tolerance={"beauty": 0.1})


def brdfkit_errors():
    import brdfkit.errors
    return brdfkit.errors


@pytest.mark.parametrize("spec", [
    {"type": "lambert", "reflectance": 0.0},
    {"type": "diffuse", "reflectance": 0.0},
    {"type": "phong", "sampling": "uniform", "diffuse_reflectance": 0.0, "exponent": 10},
    {"type": "phong", "sampling": "cosine", "diffuse_reflectance": 0.0, "exponent": 10},
], ids=["black-lambert", "black-diffuse", "phong-kd0-uniform", "phong-kd0-cosine"])
def test_zero_weights_where_the_bsdf_is_black_are_samples_not_rejections(spec):
    """A zero weight where eval is 0 (a black BSDF, a Phong lobe beyond 90 degrees)
    is a sample of the sampler's distribution: counting it as 'no sample' made
    these correct BSDFs fail the mass and chi-square tests."""
    rec = sampling.sampling(mi.load_dict(spec), seed=1)
    assert rec.verdict != "fail", rec.summary
    assert all(abs(r["sampled_mass"] - 1) < 1e-6 for r in rec.figures["per_angle"])


def test_bad_angles_are_a_parameter_error():
    import brdfkit
    b = mi.load_dict({"type": "lambert"})
    for bad in ([90.0], [-5.0], [181.0], [float("nan")], []):
        with pytest.raises(brdfkit.ParameterError, match="angles"):
            energy.energy(b, angles=bad)
        with pytest.raises(brdfkit.ParameterError, match="angles"):
            sampling.sampling(b, angles=bad)


def test_lobe_domain_maps_directions_back_to_their_cells():
    """Domains.forward_jit and cell_index_jit are inverse maps: a point in the middle
    of a cell comes back to that cell, in stretched and plain domains; and the
    Jacobian integrates to the sphere's 4 pi."""
    from brdfkit.validate import domain
    doms = domain.Domains([domain.LobeDomain((0.3, -0.2, 0.9), k=3.0), domain.LobeDomain(),
                           domain.LobeDomain((0.0, 0.0, -1.0), k=8.0)])
    res = 16
    row, col = np.meshgrid(np.arange(res), np.arange(2 * res), indexing="ij")
    p = np.stack([-np.pi + (col.ravel() + 0.5) * np.pi / res,
                  -1 + (row.ravel() + 0.5) * 2 / res], -1)
    for r in range(3):
        own = np.full(len(p), r)
        wo, jac = doms.forward_jit(p, own)
        cells = np.array(doms.cell_index_jit(wo, mi.UInt32(own.astype(np.uint32)), res))
        assert np.array_equal(cells, row.ravel() * 2 * res + col.ravel())
    n = 400
    x, y = np.meshgrid(-np.pi + (np.arange(2 * n) + 0.5) * np.pi / n,
                       -1 + (np.arange(n) + 0.5) * 2 / n)
    q = np.stack([x.ravel(), y.ravel()], -1)
    _, jac = doms.forward_jit(q, np.zeros(len(q)))
    assert abs(np.array(jac).sum() * (np.pi / n) * (2 / n) - 4 * np.pi) < 1e-3


def test_angles_between_float32_directions_are_accurate_at_small_angles():
    """The refinement's angles (sphere._angle) of float32 unit vectors 1e-5 rad apart
    are 1e-5 to float32 rounding; arccos of their dot product reads 0 or 3e-4."""
    from brdfkit.validate import sphere
    gen = np.random.default_rng(4)
    a = gen.normal(size=(200, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    t = np.cross(a, gen.normal(size=(200, 3)))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    for angle in (1e-5, 1e-3, 1.0, 3.0):
        b = np.cos(angle) * a + np.sin(angle) * t
        a32, b32 = a.astype(np.float32).astype(float), b.astype(np.float32).astype(float)
        assert np.abs(sphere._angle(a32, b32) - angle).max() < 3e-7


def test_a_step_read_as_a_lobe_is_refined_to_float32_resolution_not_to_the_budget(llvm_rgb):
    """Mitsuba's rough dielectric at 45 degrees: the pdf steps at the horizon, where the
    lobe search finds "lobes" of half-width 1e-7 (its smallest delta).  The chi-square
    cells' cubature refines around them to peaks.FLOAT32_RESOLVED and converges; it once
    split boxes there until its budget (266,000 of 300,000 boxes), at the same p-value."""
    bsdf = mi.load_dict({"type": "roughdielectric", "distribution": "beckmann",
                         "alpha": 0.5, "int_ior": 1.5, "ext_ior": 1.0})
    rows, _, cub, lobes = sampling.sampling_table([bsdf], [45.0], samples=200_000)
    assert min(lb["half_width"] for lb in lobes[0]) < 1e-6        # the step, as a lobe
    assert cub.converged.all() and cub.boxes < sampling.MAX_BOXES / 10
    assert rows[0]["p_value"] > 1e-3


def test_the_assertions_take_the_material_language_and_refuse_a_bad_tolerance():
    from brdfkit.errors import ParameterError
    from brdfkit.testing import assert_energy_conserving, assert_valid_bsdf
    assert_valid_bsdf("lambert")                       # a catalog name, as on the CLI
    assert_energy_conserving('{"type": "lambert", "reflectance": 0.5}')
    with pytest.raises(AssertionError, match="albedo > 1"):
        assert_energy_conserving('{"type": "lambert", "reflectance": 1.2}')
    for bad in (-1, float("inf"), float("nan"), True):
        with pytest.raises(ParameterError, match="tolerance"):
            assert_energy_conserving("lambert", tolerance=bad)
    with pytest.raises(ParameterError, match="tolerance"):
        assert_valid_bsdf("lambert", tolerance=-1)
    with pytest.raises(TypeError, match="mitsuba BSDF"):
        assert_energy_conserving(3.0)


@pytest.mark.slow
@pytest.mark.parametrize("model", ["phong", "blinnphong"])
def test_a_lobe_narrower_than_float32_resolves_is_skipped_never_failed(llvm_rgb, model):
    """Phong at 1e10 has half-width sqrt(2 ln 2 / n) = 1.2e-5 rad, below 300 float32
    steps (1.8e-5): energy and sampling are 'skipped', saying why; at 1e9 (3.7e-5)
    they are measured, and the energy is the analytic ks + kd at normal incidence."""
    from brdfkit.validate.peaks import FLOAT32_RESOLVED
    assert np.sqrt(2 * np.log(2) / 1e10) < FLOAT32_RESOLVED < np.sqrt(2 * np.log(2) / 1e9)
    for n in (1e10, 3e38):
        res = validate(mi.load_dict({"type": model, "exponent": n}),
                       checks=["energy", "sampling"])
        for name, r in res.items():
            assert r.verdict == "skipped", (n, name, r.summary)
            assert "narrower than float32" in r.summary
    res = validate(mi.load_dict({"type": "phong", "exponent": 1e9}), checks=["energy"])
    assert res["energy"].verdict == "pass"


@pytest.mark.slow
def test_a_narrow_lobe_whose_pdf_is_nan_elsewhere_fails_sampling_not_skipped(llvm_rgb):
    """The sampling check stops before its chi-square cubature when a lobe is
    narrower than float32 resolves; a pdf that is NaN away from the lobe (a Phong lobe
    alone: no sample goes there) is still met before that stop (the lobe search and
    the pdf's integral over the sphere query ``pdf`` everywhere), and fails."""
    class NanAside(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.inner = mi.load_dict({"type": "phong", "exponent": 1e10,
                                       "diffuse_reflectance": 0.0})
            self.m_flags, self.m_components = self.inner.m_flags, self.inner.m_components

        def _nan(self, wo, value):
            return dr.select(wo.x > 0.5, dr.nan, value)

        def sample(self, ctx, si, s1, s2, active=True):
            return self.inner.sample(ctx, si, s1, s2, active)

        def eval(self, ctx, si, wo, active=True):
            return self.inner.eval(ctx, si, wo, active)

        def pdf(self, ctx, si, wo, active=True):
            return self._nan(wo, self.inner.pdf(ctx, si, wo, active))

        def eval_pdf(self, ctx, si, wo, active=True):
            value, pdf = self.inner.eval_pdf(ctx, si, wo, active)
            return value, self._nan(wo, pdf)

        def traverse(self, callback):
            pass

    res = validate(NanAside(mi.Properties()), checks=["sampling"])["sampling"]
    assert res.verdict == "fail" and "non-finite" in res.summary, res.summary
    plain = validate(mi.load_dict({"type": "phong", "exponent": 1e10}), checks=["sampling"])
    assert plain["sampling"].verdict == "skipped"


@pytest.mark.slow
def test_the_stability_sweep_marks_float32_lobes_as_their_own_state(llvm_rgb):
    from brdfkit.studies import stability
    data = stability.run(stability.Config(models=("phong normalized / lobe",),
                                          exponents=(100.0, 3e38), angles=(0.0, 60.0)))
    states = {(p["value"], p["theta_deg"]): p["state"] for p in data["points"]}
    assert {s for (v, _), s in states.items() if v == 3e38} == {"float32"}
    assert "float32" not in {s for (v, _), s in states.items() if v == 100.0}


def test_to_numpy_gives_each_channel_its_row_and_broadcasts_a_constant_one():
    """A nested Dr.Jit array as a (channels, width) numpy array, in the dtype asked
    for, a channel of width 1 (a literal) repeated along its row."""
    x = dr.arange(mi.Float, 5) * 0.5
    c = query.to_numpy(mi.Color3f(0.25, x, 2 * x))
    assert c.shape == (3, 5) and c.dtype == np.float64
    assert np.array_equal(c, [[0.25] * 5, 0.5 * np.arange(5), np.arange(5.0)])
    v = query.to_numpy(mi.Vector3f(x, x, x), np.float32)
    assert v.dtype == np.float32 and np.array_equal(v[2], 0.5 * np.arange(5))
    assert np.array_equal(query.to_numpy(x), 0.5 * np.arange(5))

"""The ashikhminshirley plugin's physics: Ashikhmin & Shirley's formulas (eqs. 2-5), the
closed-form albedo of their diffuse term, their energy bound, the tangent frame of the
(nu, nv) lobe, and their sampling routine.  The contract is tests/test_contract.py's."""

import numpy as np
import pytest

import mitsuba as mi

from brdfkit.validate import energy, validate

from ngan_formulas import ashikhmin_shirley, assert_quarter_turn, local_pairs, plugin_f


@pytest.mark.parametrize("nu, nv", [(10, 10), (1000, 10), (100, 3000)])
def test_eval_is_the_papers_formula(nu, nv):
    wi, wo = local_pairs(4000, seed=5)
    params = {"exponent": nu} if nu == nv else {"nu": nu, "nv": nv}
    b = mi.load_dict({"type": "ashikhminshirley", "diffuse_reflectance": 0.4,
                      "specular_reflectance": 0.3, **params})
    want = ashikhmin_shirley(wi, wo, 0.4, 0.3, nu, nv)
    assert np.allclose(plugin_f(b, wi, wo), want, rtol=5e-4, atol=1e-6 * want.max())


@pytest.mark.parametrize("rd, rs", [(1.0, 0.0), (0.6, 0.3)])
def test_the_diffuse_terms_albedo_is_rd_one_minus_rs_times_its_fresnel_factor(rd, rs):
    """int f_d cos dwo = 28/23 Rd (1 - Rs)(1 - (1 - cos_i/2)^5) int_0^1 2 mu (1 - (1 -
    mu/2)^5) dmu, and that integral is 23/28: the albedo is Rd (1 - Rs)(1 - (1 -
    cos_i/2)^5) (31/32 Rd (1 - Rs) at normal incidence).  The diffuse component alone
    (ctx.component = 0), by a midpoint quadrature in (theta_o, phi_o)."""
    b = mi.load_dict({"type": "ashikhminshirley", "diffuse_reflectance": rd,
                      "specular_reflectance": rs})
    ctx = mi.BSDFContext()
    ctx.component = 0
    n = 400
    t = (np.arange(n) + 0.5) / n * np.pi / 2
    p = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    T, P = np.meshgrid(t, p, indexing="ij")
    wo = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    for theta in (0.0, 40.0, 80.0):
        ti = np.radians(theta)
        wi = np.broadcast_to([np.sin(ti), 0.0, np.cos(ti)], wo.shape)
        f = plugin_f(b, wi, wo, ctx)
        quad = np.sum(f * wo[:, 2] * np.sin(T).ravel()) * (np.pi / 2 / n) * (np.pi / n)
        want = rd * (1 - rs) * (1 - (1 - np.cos(ti) / 2) ** 5)
        assert quad == pytest.approx(want, rel=2e-3)


@pytest.mark.parametrize("rs", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("n", [1, 3000])
def test_with_rd_and_rs_at_most_one_the_albedo_stays_below_one(rs, n):
    """The paper's coupling keeps the sum below 1 (measured over 0-89 degrees)."""
    rec = energy.energy(mi.load_dict({"type": "ashikhminshirley", "exponent": n,
                                      "diffuse_reflectance": 1.0,
                                      "specular_reflectance": rs}),
                        angles=[0, 30, 60, 80, 89])
    ch = rec.figures["channels"]
    quad, err = np.array(ch["quadrature"])[:, 0], np.array(ch["quadrature_error"])[:, 0]
    assert np.all(quad <= 1 + err + 1e-4), quad


def test_the_exponents_belong_to_the_tangent_axes():
    spec = {"type": "ashikhminshirley", "diffuse_reflectance": 0.2}
    uv = mi.load_dict({**spec, "nu": 1000, "nv": 10})
    vu = mi.load_dict({**spec, "nu": 10, "nv": 1000})
    assert_quarter_turn(uv, vu, seed=6)


@pytest.mark.slow
@pytest.mark.parametrize("params, seed", [
    ({"exponent": 1}, 0), ({"exponent": 100}, 0), ({"exponent": 1e4}, 0),
    *(({"nu": 1000, "nv": 10}, s) for s in (0, 1, 2)),        # the anisotropic routine:
    *(({"nu": 10, "nv": 1e4}, s) for s in (0, 1, 2))])        # three seeds each
def test_their_sampling_routine_matches_the_pdf(params, seed):
    b = mi.load_dict({"type": "ashikhminshirley", "diffuse_reflectance": 0.3,
                      "specular_reflectance": 0.6, **params})
    rec = validate(b, checks=("sampling",), seed=seed, significance=1e-4)["sampling"]
    assert rec.verdict != "fail", rec.summary

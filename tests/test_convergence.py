"""The convergence study: noise laws, time to error, bias floors, per-reference Pareto
fronts, its CLI and JSON, and the cost model's algebra (brdfkit.studies.cost)."""

import json
import math
import os
import statistics

import pytest

from brdfkit import render
from brdfkit.cli import main
from brdfkit.errors import ParameterError
from brdfkit.materials import resolve
from brdfkit.studies import convergence, cost

SHARP = {"type": "phong", "exponent": 1000, "diffuse_reflectance": 0.1,
         "specular_reflectance": 0.8}
SHARPER = {"type": "phong", "exponent": 1e4, "diffuse_reflectance": 0.1,
           "specular_reflectance": 0.8}


def named(spec, name):
    m = resolve(spec)
    m.name = name
    return m


@pytest.fixture(scope="module")
def conv():
    """One run: Lambert against Oren-Nayar sigma 0.6, a sharp Phong against a copy of
    itself (an unbiased 'reference'), and a sharper Phong's lobe and cosine sampling,
    in studio (a constant ambient term and a point light); timed renders of 0.1 s."""
    import brdfkit
    brdfkit.set_variant("llvm_ad_rgb")
    lam, sharp, sharper = resolve("lambert"), named(SHARP, "sharp"), named(SHARPER, "sharper")
    return convergence.run(convergence.Config(
        scene="studio", materials=(lam, sharp, sharper),
        strategies={"lambert": ("lobe", "uniform", "mis", "bsdf"),
                    "sharp": ("lobe", "uniform", "mis"), "sharper": ("lobe", "cosine")},
        references={"lambert": resolve("orennayar-0.6"), "sharp": named(SHARP, "sharp-copy")},
        res=32, reference_spp=2048, min_seconds=0.1))


def by(conv):
    return {(s["material"], s["strategy"]): s for s in conv["series"]}


@pytest.mark.slow
def test_unbiased_strategies_converge_as_one_over_spp(conv):
    checked = 0
    for s in conv["series"]:
        if s["strategy"] in ("lobe", "mis") and s["material"] != "sharper" or \
                s["material"] == "lambert" and s["strategy"] == "uniform":
            assert s["slope"] == pytest.approx(-1, abs=0.15), s
            assert s["converges"] and s["time_to_error"] > 0
            checked += 1
    assert checked == 7


@pytest.mark.slow
def test_bsdf_only_sampling_never_converges_under_a_point_light(conv):
    """studio's key light is a point: BSDF samples never hit it, so the image lacks it
    and its error against the MIS image does not fall as 1/spp (no time to error)."""
    s = by(conv)[("lambert", "bsdf")]
    assert s["slope"] > convergence.SLOPE_LIMIT and not s["converges"]
    assert s["time_to_error"] is None and s["seconds_per_spp"] is None


def test_uniform_sampling_of_a_sharp_lobe_has_far_higher_variance(conv):
    lobe, uniform = by(conv)[("sharp", "lobe")], by(conv)[("sharp", "uniform")]
    assert all(u > 30 * l for u, l in zip(uniform["relmse"], lobe["relmse"]))
    assert uniform["noise_constant"] > 30 * lobe["noise_constant"]


def test_lobe_sampling_of_phong_at_n_1e4_reaches_the_target_far_sooner_than_cosine(conv):
    """Cosine sampling of a cos^1e4 lobe hits it about once in 1e4 samples: its relMSE
    variance is orders of magnitude above lobe sampling's, so either it does not
    even fall as 1/spp over 4-128 spp (no time to error) or its time is over 5x
    lobe sampling's: far beyond the spread of timings (a few 10 %)."""
    lobe, cosine = by(conv)[("sharper", "lobe")], by(conv)[("sharper", "cosine")]
    assert lobe["converges"] and lobe["time_to_error"] > 0
    assert lobe["time_to_error"] == pytest.approx(
        lobe["noise_constant"] / conv["target"] * lobe["seconds_per_spp"])
    assert cosine["time_to_error"] is None or \
        cosine["time_to_error"] > 5 * lobe["time_to_error"], (cosine, lobe)


def test_timings_are_of_renders_long_enough_to_resolve(conv):
    """The reported figures are the median of the repeats' seconds per spp, and the
    larger of their half range and their relative standard deviation pooled over every
    timed series of the study (how close the repeats come is the machine's business,
    not asserted: one repeat three times the median failed here on a loaded machine)."""
    assert conv["min_seconds"] == 0.1
    timed = [s for s in conv["series"] if s["timing"] is not None]
    assert len(timed) >= 2
    per_spp = [[t / s["timing"]["spp"] for t in s["timing"]["seconds"]] for s in timed]
    ss = sum((x / statistics.fmean(p) - 1) ** 2 for p in per_spp for x in p)
    rel = math.sqrt(ss / sum(len(p) - 1 for p in per_spp))      # pooled, computed here
    for s, p in zip(timed, per_spp):
        assert s["timing"]["repeats"] == 3 and len(p) == 3
        assert sorted(s["timing"]["seconds"])[1] >= conv["min_seconds"]
        assert s["seconds_per_spp"] == pytest.approx(sorted(p)[1])
        assert s["timing"]["pooled_relative_sd"] == pytest.approx(rel)
        assert s["seconds_per_spp_spread"] == pytest.approx(
            max((max(p) - min(p)) / 2, rel * sorted(p)[1]))


def test_the_bias_floor_of_a_material_against_itself_is_zero_within_its_noise(conv):
    b = by(conv)[("sharp", "lobe")]["bias_floor"]
    assert abs(b["relmse_estimate"]) < 4 * b["relmse_stderr"], b
    assert not b["resolved"] and b["relmse_noise"] > 0
    assert b["relmse_raw"] == pytest.approx(b["relmse_estimate"] + b["relmse_noise"])
    assert b["delta_e_mean"] < 0.5 * b["delta_e_raw"] + 0.1


def test_lambert_against_orennayar_has_a_clear_bias_floor(conv):
    s = by(conv)[("lambert", "lobe")]
    b = s["bias_floor"]
    assert b["resolved"] and b["relmse"] > 10 * b["relmse_stderr"], b
    assert b["delta_e_mean"] > 0.5 and b["delta_e_mean"] > 3 * b["delta_e_noise"]
    assert s["reference"] == "orennayar-0.6"
    # the same floor for every strategy (it is the converged images'), and the total
    # error against the reference stops falling at it: the last point is above it
    for st in ("uniform", "mis"):
        assert by(conv)[("lambert", st)]["bias_floor"] == b
    assert s["total_relmse"][-1] > b["relmse"]


def test_crossover_is_the_cost_model_of_its_series(conv):
    g = next(g for g in conv["groups"] if g["reference"] == "orennayar-0.6")
    assert g["exact"] and g["candidates"] == ["lambert"] and g["k_exact"] > 0
    s = by(conv)[("lambert", "lobe")]
    t = s["crossover_seconds"]
    assert t is not None and t >= 0
    expect = cost.crossover(s["bias_floor"]["relmse"], s["k"], g["k_exact"])
    assert t == pytest.approx(expect)
    assert s["crossover_seconds_max"] is None or s["crossover_seconds_max"] >= t


def test_pareto_fronts_are_per_reference(conv):
    series = conv["series"]
    members = {g["reference"]: {g["reference"], *g["candidates"]} for g in conv["groups"]}
    assert set(members) == {"orennayar-0.6", "sharp-copy", "sharper"}
    assert [f["reference"] for f in conv["pareto"]] == [g["reference"]
                                                         for g in conv["groups"]]
    for front in conv["pareto"]:
        assert front["points"]
        mats = {series[p["series"]]["material"] for p in front["points"]}
        assert mats <= members[front["reference"]], (front["reference"], mats)
        # not dominated by any point of its own group
        pts = convergence.group_points(series, next(g for g in conv["groups"]
                                                    if g["reference"] == front["reference"]))
        for p in front["points"]:
            assert not any(t < p["seconds"] and e < p["relmse"] for t, e, _, _ in pts)


@pytest.mark.slow
def test_figures_and_summary(conv, tmp_path):
    files = convergence.figures(conv, str(tmp_path))
    assert set(files) == {"error_time", "time_to_error"}
    for rel in files.values():
        assert os.path.getsize(tmp_path / rel) > 1000
    lines = convergence.summary(conv)
    assert any("orennayar-0.6" in line for line in lines)
    from brdfkit.report.study_pages import PAGES
    html = PAGES["convergence"]({**conv, "files": files}, str(tmp_path))
    assert "Study: convergence in studio" in html and "floor relMSE" in html
    json.dumps(conv, allow_nan=False, default=float)        # no inf in the data


# -- the cost model --------------------------------------------------------------------

def test_cost_model_algebra():
    bias, ka, ke = 0.01, 0.002, 0.005
    t = cost.crossover(bias, ka, ke)
    assert t == pytest.approx((ke - ka) / bias)
    # at t* the two expected errors are equal; before it the approximation is better
    assert cost.error_at_time(t, bias, ka) == pytest.approx(cost.error_at_time(t, 0, ke))
    assert cost.error_at_time(t / 2, bias, ka) < cost.error_at_time(t / 2, 0, ke)
    assert cost.error_at_time(2 * t, bias, ka) > cost.error_at_time(2 * t, 0, ke)
    assert cost.crossover(bias, ke, ka) == 0.0          # the exact model is cheaper
    assert cost.crossover(0.0, ka, ke) == math.inf      # no bias: never
    assert cost.error_at_time(1e9, bias, ka) == pytest.approx(bias)
    c = 0.7
    spp = [4, 8, 16, 32]
    assert cost.noise_constant(spp, [c / s for s in spp]) == pytest.approx(c)
    assert cost.noise_constant_error(spp, [c / s for s in spp]) == pytest.approx(0, abs=1e-12)
    assert cost.noise_constant([4, 8], [None, float("nan")]) != cost.noise_constant([4], [1])
    assert cost.time_to_error(c, 1e-3, 2e-4) == pytest.approx(c / 1e-3 * 2e-4)
    # round_spp keeps passes large: never a prime spp above one pass
    from brdfkit.render import pass_size
    for spp in (683, 1459, 4099):
        r = cost.round_spp(spp, 64)
        assert r >= spp and pass_size(r, 64) >= 256


def test_timed_renders_run_at_powers_of_two_and_compile_no_render_kernel_of_their_own(
        monkeypatch, launched_kernels):
    # the power of two nearest by ratio: within sqrt(2) of the spp asked for
    for spp in (1, 3, 90, 700, 730, 5000, 3e6):
        t = cost.timing_spp(spp)
        assert t & (t - 1) == 0 and 1 <= t <= render.MAX_SPP
        assert t == render.MAX_SPP or 2 ** -0.5 <= t / max(spp, 1) <= 2 ** 0.5
    # Mitsuba compiles one render kernel for every power-of-two pass (from 4 spp, where
    # it starts to coalesce samples): the timed renders (at least start_spp = 8) launch
    # the render kernel of a render at 4 spp (the kernels each pass launched, as
    # render() reads them).  Through mi.render, as for a scene brdfkit.wavefront does not
    # render (its own passes launch one kernel for every spp: tests/test_wavefront.py)
    monkeypatch.setenv(render.MI_RENDER_VAR, "1")
    launched = launched_kernels
    mat = resolve("ggx-0.1")
    render.render("point", mat, spp=4, res=32, progress=False)
    big = max(ops for ops, _ in launched) // 2
    kernels = {k for ops, k in launched if ops >= big}
    launched.clear()
    t = cost.seconds_per_spp("point", mat, res=32, min_seconds=0.02, repeats=2, seed=3)
    assert t["spp"] & (t["spp"] - 1) == 0 and t["spp"] >= 8
    timed = {k for ops, k in launched if ops >= big}
    assert len(kernels) == 1 and timed == kernels
    # a render at another spp launches another kernel: the test can fail
    launched.clear()
    render.render("point", mat, spp=100, res=32, progress=False)
    assert {k for ops, k in launched if ops >= big} - kernels


# -- configuration, CLI and JSON -------------------------------------------------------

@pytest.mark.parametrize("kw, name", [
    ({"target": 0.0}, "--target"),
    ({"target": 1.5}, "--target"),
    ({"repeats": 1}, "--repeats"),
    ({"min_seconds": 0}, "--min-seconds"),
    ({"min_seconds": float("nan")}, "--min-seconds"),
    ({"references": {"nope": resolve("ggx-0.1")}}, "--references.nope"),
    ({"references": {"lambert": named("ggx-0.1", "lambert-x")}, "strategies": {"ggx": ("mis",)}},
     "--strategies.ggx"),
])
def test_config_errors_name_the_parameter(kw, name):
    with pytest.raises(ParameterError) as info:
        convergence.Config(materials=(resolve("lambert"),), **kw).check("--")
    assert info.value.name == name and "\n" not in str(info.value)


def test_references_in_settings_and_portable_settings():
    mats = [resolve("lambert"), resolve("orennayar-0.3")]
    c = convergence.Config.from_settings({"references": {"lambert": "orennayar-0.3"}}, mats, 0)
    assert c.scene == "studio" and c.reference_of(mats[0]) == "orennayar-0.3"
    assert [m.name for m in c.measured()] == ["lambert", "orennayar-0.3"]
    table = c.portable_settings({"references": {"lambert": "orennayar-0.3"}})["references"]
    assert table == {"lambert": {"name": "orennayar-0.3", "bsdf": mats[1].spec}}
    again = convergence.Config.from_settings({"references": table}, mats, 0)
    assert again.references["lambert"].spec == mats[1].spec
    # a reference outside the materials is measured too, with its own sampling
    c = convergence.Config.from_settings({"references": {"lambert": "orennayar-0.6"}},
                                         mats[:1], 0)
    assert [m.name for m in c.measured()] == ["lambert", "orennayar-0.6"]
    assert c.strategies_of(c.measured()[1]) == ["lobe"]
    # a material named as its own reference has none
    c = convergence.Config(materials=(mats[0],), references={"lambert": mats[0]})
    assert c.reference_of(mats[0]) is None


@pytest.mark.slow
def test_cli_convergence_with_a_reference_writes_the_cost_and_bias(tmp_path, capsys):
    j = tmp_path / "c.json"
    code = main(["study", "convergence", "--scene", "furnace", "--res", "16",
                 "--reference-spp", "256", "--target", "0.01", "--repeats", "2",
                 "--min-seconds", "0.05", "--reference", "lambert=orennayar-0.6",
                 "--out", str(tmp_path / "c"), "--json", str(j), "lambert"])
    out = capsys.readouterr().out
    assert code == 0, out
    d = json.loads(j.read_text())
    assert d["target"] == 0.01 and d["repeats"] == 2 and d["min_seconds"] == 0.05
    # each timing's median render (what seconds per spp is taken from) lasted that long
    assert all(statistics.median(x["timing"]["seconds"]) >= 0.05
               for x in d["series"] if x["timing"])
    s = d["series"][0]
    assert set(s) >= {"material", "strategy", "spp", "seconds", "relmse", "seconds_per_spp",
                      "seconds_per_spp_spread", "noise_constant", "time_to_error", "target",
                      "bias_floor", "crossover_seconds"}
    assert set(s["bias_floor"]) >= {"relmse", "delta_e_mean"}
    assert {x["material"] for x in d["series"]} == {"lambert", "orennayar-0.6"}
    assert [x["strategy"] for x in d["series"] if x["material"] == "orennayar-0.6"] == ["lobe"]
    assert os.path.exists(tmp_path / "c" / "convergence-error-time.png")
    assert "orennayar-0.6" in out


@pytest.mark.parametrize("args, needle", [
    (["--reference", "lambert"], "--reference='lambert'"),
    (["--reference", "nope=ggx-0.1"], "--references.nope"),
    (["--reference", "lambert=no-such-thing"], "--reference lambert"),
    (["--target", "0"], "--target"),
    (["--repeats", "1"], "--repeats"),
    (["--min-seconds", "0"], "--min-seconds must be a finite number > 0"),
    (["--min-seconds", "inf"], "--min-seconds"),
])
def test_cli_convergence_bad_input_exits_2(args, needle, capsys):
    code = main(["study", "convergence", "--scene", "furnace", *args, "lambert"])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and "Traceback" not in err


def test_pooled_spreads_raise_a_chance_agreement_and_leave_failures_alone():
    """Two repeats that agree by chance get the scatter of all the renders timed with
    them; a failed timing (an exception) and a single render (no scatter) are kept."""
    lucky = {"seconds_per_spp": 0.18917, "spread": 2e-5, "spp": 1,
             "seconds": [0.18915, 0.18919]}
    loose = {"seconds_per_spp": 0.1, "spread": 0.005, "spp": 2, "seconds": [0.19, 0.21]}
    exc = RuntimeError("render failed")
    out = cost.pool_spreads([lucky, exc, loose])
    rel = math.sqrt(((0.18915 / 0.18917 - 1) ** 2 + (0.18919 / 0.18917 - 1) ** 2
                     + 2 * 0.05 ** 2) / 2)
    assert out[1] is exc and lucky["pooled_dof"] == 2
    assert lucky["spread"] == pytest.approx(rel * 0.18917) and lucky["half_range"] == 2e-5
    assert loose["spread"] == pytest.approx(max(0.005, rel * 0.1))
    one = {"seconds_per_spp": 1.0, "spread": 0.0, "spp": 2, "seconds": [2.0]}
    cost.pool_spreads([one])
    assert one["spread"] == 0.0 and one["pooled_dof"] == 0

"""The study sections of the page show the answer at a glance."""

import re

from brdfkit.report import study_pages


def _points():
    pts = []
    for v in (1.0, 10.0, 100.0):
        for t in (0.0, 45.0, 80.0):
            state = "variance" if (v == 100.0 and t > 0) else "ok"
            pts.append({"model": "phong normalized / lobe", "variant": "llvm_ad_rgb",
                        "parameter": "exponent", "value": v, "theta_deg": t, "state": state})
    pts.append({"model": "ggx / visible normals", "variant": "llvm_ad_rgb",
                "parameter": "alpha", "value": 0.001, "theta_deg": 0.0, "state": "float32"})
    return pts


def test_stability_is_summarised_per_model_with_the_points_folded_away(tmp_path):
    data = {"points": _points(), "variance_limit": 0.1, "files": {}}
    counts = study_pages.stability_counts(data["points"])
    assert counts[("phong normalized / lobe", "llvm_ad_rgb")] == {"ok": 7, "variance": 2}
    assert counts[("ggx / visible normals", "llvm_ad_rgb")] == {"float32": 1}
    page = study_pages.stability(data, str(tmp_path))
    summary, folded = page.split("<details>")
    # one summary row per model with its total, and no point rows outside <details>
    rows = re.findall(r"<tr><td>([^<]+)</td><td>llvm_ad_rgb</td><td class=\"num\">(\d+)</td>",
                      summary)
    assert rows == [("phong normalized / lobe", "9"), ("ggx / visible normals", "1")]
    assert "exponent = 100" not in summary
    assert "The 3 points that are not ok" in folded
    assert folded.count("exponent = 100") == 2 and folded.count("alpha = 0.001") == 1


def test_costs_show_the_digits_their_spread_supports_and_mark_non_finite_values():
    """A printed cost is a claim: no more digits than its spread, NaN never hidden."""
    assert study_pages._duration(0.02384, 0.0031) == "24 ± 3 ms"
    assert study_pages._duration(1.234, 0.25) == "1.2 ± 0.2 s"
    assert study_pages._plusminus(2.195e-4, 2.58e-5, 1e6) == "220 ± 30"
    assert study_pages._noise_constant({"noise_constant": 0.36003,
                                        "noise_constant_error": 0.0163}) == "0.360 ± 0.006"
    for bad in (float("nan"), float("inf")):
        assert "nonfinite" in study_pages._duration(bad, 0.001)
        assert "nonfinite" in study_pages._plusminus(bad, 0.1)
    assert study_pages._plusminus(None, 0.1) == "–" and "not timed" in study_pages._duration(None)

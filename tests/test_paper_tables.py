"""The paper's published tables, re-analysed: what reproduces (Table 4) and what does not (Table 8, Eq. (14))."""

import json

import numpy as np
import pytest

from fjfsim.calibration.design import central_composite
from fjfsim.calibration.paper_tables import run
from fjfsim.shipped import paper_reported, paper_table


@pytest.fixture(scope="module")
def output_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("paper_tables")


@pytest.fixture(scope="module")
def results(output_dir):
    return run(output_dir)


def test_table4_sums_of_squares_reproduced_from_table3(results):
    computed = {r["source"].lower(): r for r in results["plackett_burman"]["anova"]}
    for printed in paper_table("table4_pb_anova_reported"):
        mine = computed[printed["source"].lower()]
        reported = float(printed["sum_of_squares"])
        # Responses are printed to 0.01; E is the closest call (3.853 vs 3.83).
        assert abs(mine["sum_of_squares"] - reported) <= max(0.03, 0.005 * reported), printed["source"]
        assert mine["df"] == int(printed["df"])
    assert all(c["within_rounding"] for c in results["plackett_burman"]["comparison"])


def test_table3_is_the_standard_12_run_plackett_burman_reordered(results):
    order = results["plackett_burman"]["standard_run_of_each_paper_run"]
    assert results["plackett_burman"]["design_is_standard_pb12"]
    assert sorted(order) == list(range(1, 14)) and order[-1] == 13  # run 13 is the centre point


def test_table5_reading_best_run_and_interval(results):
    ascent = results["steepest_ascent"]
    assert ascent["best_run"] == 2
    assert ascent["interval_around_best_run"] == [1, 3]
    assert ascent["target_bracketed_by_runs"] == [1, 2]
    assert ascent["path_reproduces_table5_settings"]
    first = ascent["runs"][0]
    assert first["relative_error_pct"] == pytest.approx(100 * (29.85 - 26.72) / 29.85)
    # The printed errors fit 100 (T - y) / y with one reference T near 30.61 deg, not 29.85.
    implied = ascent["printed_error_read_back"]["reference_if_divided_by_simulated"]
    assert implied["max"] - implied["min"] < 0.02 and implied["mean"] == pytest.approx(30.61, abs=0.01)


def test_table7_is_a_rotatable_ccd_with_20_runs(results):
    ccd = results["central_composite"]
    assert ccd["runs_present"] == list(range(1, 21))
    assert ccd["composition"] == {"factorial": 8, "axial": 6, "center": 6}
    coded = np.array([[float(r[f]) for f in "ADG"] for r in paper_table("table7_ccd_runs")])
    np.testing.assert_array_equal(np.round(central_composite(3, n_center=6), 2), coded)


def test_table8_does_not_follow_from_table7(results):
    ccd = results["central_composite"]
    by_source = {c["source"]: c for c in ccd["comparison_with_table8"]}
    assert by_source["Cor Total"]["within_rounding"]  # the responses total the same variation...
    assert not by_source["Model"]["within_rounding"]  # ...but the fit does not
    assert ccd["full_quadratic"]["summary"]["r2"] == pytest.approx(0.4974, abs=1e-3)
    assert ccd["full_quadratic"]["anova"][0]["p_value"] > 0.05
    assert ccd["backward_elimination_alpha_0_05"]["terms"] == []


def test_eq14_at_reported_optimum_misses_the_target(results):
    optimum = results["central_composite"]["reported_optimum"]
    np.testing.assert_allclose(optimum["coded"], [-0.2, 0.5, -0.8875], atol=1e-12)
    reported = paper_reported()
    a, d, g = (reported[f"calibrated_{n}"] for n in ("poisson_fjf", "static_friction_fjf_fjf",
                                                      "static_friction_fjf_steel"))
    eq14 = 55.51 - 92.01 * a - 62.26 * d - 31.35 * g + 72.79 * a * d + 77.25 * d * g + 110.06 * a**2
    assert optimum["eq14_actual_units_deg"] == pytest.approx(eq14)
    assert abs(eq14 - reported["physical_angle_of_repose"]) > 5
    assert optimum["full_quadratic_deg"] == pytest.approx(31.87, abs=0.01)


def test_target_unreachable_in_factorial_box_reachable_to_axial_extent(results):
    box, axial = results["central_composite"]["target_search"]
    assert not box["reachable"] and box["reachable_interval_deg"][0] > 29.85
    assert axial["reachable"] and axial["predicted_deg"] == pytest.approx(29.85, abs=1e-6)
    assert axial["level_set"]["sample_count"] > 10


def test_outputs_keep_printed_values_apart(results, output_dir):
    written = json.loads((output_dir / "paper_tables.json").read_text())
    assert written == results
    assert (output_dir / "paper_tables.md").read_text().startswith("# Re-analysis")
    for name in results["figures"]:
        assert (output_dir / name).stat().st_size > 0
    ccd = results["central_composite"]
    assert ccd["reported"]["fit_statistics"]["r2"] == 0.955
    assert ccd["full_quadratic"]["summary"]["r2"] != ccd["reported"]["fit_statistics"]["r2"]

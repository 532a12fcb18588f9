"""The paper's published tables, re-analysed: what reproduces (Table 4) and what does not (Table 8, Eq. (14))."""

import json

import numpy as np
import pytest

from fjfsim.calibration.design import central_composite
from fjfsim.calibration.paper_tables import run
from fjfsim.shipped import paper_table


def _table(name: str) -> list[dict[str, str]]:
    return paper_table(name.removesuffix(".csv"))


def _column(name: str, column: str) -> np.ndarray:
    return np.array([float(row[column]) for row in _table(name)])


def _reported(quantity: str) -> float:
    return next(float(r["value"]) for r in _table("reported_results.csv") if r["quantity"] == quantity)


TARGET = _reported("physical_angle_of_repose")
OPTIMUM = [_reported(f"calibrated_{q}") for q in ("poisson_fjf", "static_friction_fjf_fjf", "static_friction_fjf_steel")]


def _quadratic_terms(x: np.ndarray) -> np.ndarray:
    """Columns 1, A, D, G, AD, AG, DG, A^2, D^2, G^2 of the full quadratic model in three coded factors."""
    a, d, g = x.T
    return np.column_stack([np.ones(len(x)), a, d, g, a * d, a * g, d * g, a * a, d * d, g * g])


def _table7_full_quadratic():
    """Least-squares coefficients of the full quadratic on Table 7 (coded units) and its R^2 = 1 - SSE / SST."""
    coded = np.column_stack([_column("table7_ccd_runs.csv", f) for f in "ADG"])
    y = _column("table7_ccd_runs.csv", "angle_of_repose_deg")
    X = _quadratic_terms(coded)
    beta = np.linalg.lstsq(X, y, rcond=None)[0]
    r2 = 1.0 - np.sum((y - X @ beta) ** 2) / np.sum((y - y.mean()) ** 2)
    return beta, r2


def _coded_optimum() -> np.ndarray:
    """The paper's calibrated (A, D, G) in Table 6's coding: (x - level at 0) / (level at 1 - level at 0)."""
    levels = {float(r["coded"]): r for r in _table("table6_ccd_levels.csv")}
    return np.array([(x - float(levels[0.0][f])) / (float(levels[1.0][f]) - float(levels[0.0][f]))
                     for x, f in zip(OPTIMUM, "ADG")])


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
    y = _column("table5_steepest_ascent.csv", "angle_of_repose_deg")
    printed = _column("table5_steepest_ascent.csv", "relative_error_pct")
    np.testing.assert_allclose([r["relative_error_pct"] for r in ascent["runs"]], 100 * (TARGET - y) / TARGET, rtol=1e-12)
    # The printed errors are not 100 (T - y) / T with T = 29.85: read as 100 (T - y) / y, every run gives one
    # reference T = y (1 + e / 100), the same within the rounding of y and e (about 0.01 deg), and not the target.
    reference = y * (1 + printed / 100)
    implied = ascent["printed_error_read_back"]["reference_if_divided_by_simulated"]
    assert implied["mean"] == pytest.approx(reference.mean(), rel=1e-12)
    assert implied["min"] == pytest.approx(reference.min(), rel=1e-12) and implied["max"] == pytest.approx(reference.max(), rel=1e-12)
    assert reference.max() - reference.min() < 0.02 and abs(reference.mean() - TARGET) > 0.5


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
    _, r2 = _table7_full_quadratic()
    assert ccd["full_quadratic"]["summary"]["r2"] == pytest.approx(r2, rel=1e-9)
    assert r2 < 0.6 < ccd["reported"]["fit_statistics"]["r2"]  # far from the printed 0.955
    assert ccd["full_quadratic"]["anova"][0]["p_value"] > 0.05
    assert ccd["backward_elimination_alpha_0_05"]["terms"] == []


def test_eq14_at_reported_optimum_misses_the_target(results):
    optimum = results["central_composite"]["reported_optimum"]
    coded = _coded_optimum()
    np.testing.assert_allclose(optimum["coded"], coded, atol=1e-12)
    a, d, g = OPTIMUM
    eq14 = 55.51 - 92.01 * a - 62.26 * d - 31.35 * g + 72.79 * a * d + 77.25 * d * g + 110.06 * a**2  # paper Eq. (14)
    assert optimum["eq14_actual_units_deg"] == pytest.approx(eq14)
    assert abs(eq14 - TARGET) > 5
    beta, _ = _table7_full_quadratic()
    full = float(_quadratic_terms(coded[None, :])[0] @ beta)  # what Table 7's own fit predicts there
    assert optimum["full_quadratic_deg"] == pytest.approx(full, rel=1e-9)
    assert abs(full - TARGET) > 1  # neither model puts the calibrated setting on the target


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

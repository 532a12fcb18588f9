"""The diagnosis' statistics and fits on known numbers, and its ambiguity report on a cheap analytic
simulator (no DEM): two causes with the same fingerprint in the data are reported as
indistinguishable, with the measurement that separates them."""

import math

import numpy as np
import pytest
from scipy import stats

from fjfsim.calibration.store import ResultStore
from fjfsim.diagnosis import ConditionRunner, DiagnosisSettings, diagnose
from fjfsim.diagnosis import statistics as st
from fjfsim.diagnosis.candidates import Candidate, ResponseTable, fit
from fjfsim.measured import Dataset, MeasuredCondition
from fjfsim.extensions import load_extension

BASE = {"fjf": {"density": 807.87, "poisson": 0.248, "shear_modulus": 4.65e5},
        "steel": {"density": 7850.0, "poisson": 0.3, "shear_modulus": 7.94e10},
        "fjf_fjf": {"restitution": 0.25, "static_friction": 0.48, "rolling_friction": 0.045},
        "fjf_steel": {"restitution": 0.35, "static_friction": 0.309, "rolling_friction": 0.035}}


def test_welch_dof_is_n_minus_1_for_a_deterministic_simulation_and_infinite_for_a_known_sd():
    assert st.welch_dof(0.1, 5, 0.0, 3) == pytest.approx(4.0)
    assert np.isinf(st.welch_dof(0.1, 1, 0.0, 3))
    a, b = 0.1 ** 2 / 5, 0.2 ** 2 / 4
    assert st.welch_dof(0.1, 5, 0.2, 4) == pytest.approx((a + b) ** 2 / (a ** 2 / 4 + b ** 2 / 3))
    assert st.combined_variance(0.1, 4, 0.2, 4) == pytest.approx(0.01 / 4 + 0.04 / 4)


def test_residual_significance_uses_student_t_and_maps_to_an_equal_tail_normal_deviate():
    sig = st.residual_significance(0.3, 0.01, 4.0)
    assert sig["z"] == pytest.approx(3.0)
    assert sig["p"] == pytest.approx(2 * stats.t.sf(3.0, 4))
    assert abs(sig["z_equivalent"]) < 3.0 and sig["z_equivalent"] == pytest.approx(stats.norm.isf(sig["p"] / 2))


def test_goodness_of_fit_and_nested_f_test_match_scipy():
    gof = st.goodness_of_fit([1.0, -2.0, 0.5])
    assert gof["chi2"] == pytest.approx(5.25) and gof["dof"] == 3 and gof["p"] == pytest.approx(stats.chi2.sf(5.25, 3))
    f = st.nested_f_test(40.0, 8.0, 1, 9)
    assert f["F"] == pytest.approx(32.0 / 1.0) and f["p"] == pytest.approx(stats.f.sf(32.0, 1, 8))


def test_trend_finds_a_slope_and_not_noise():
    x = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    rng = np.random.default_rng(0)
    steep = st.trend(x, 0.02 * x + rng.normal(0, 0.05, 5), np.full(5, 0.05))
    flat = st.trend(x, rng.normal(0, 0.05, 5), np.full(5, 0.05))
    assert steep["slope"] == pytest.approx(0.02, rel=0.2) and steep["p"] < 0.01
    assert flat["p"] > 0.05


def test_grid_is_dense_near_neutral_and_spans_the_range():
    cand = Candidate(load_extension("cohesion"), load_extension("cohesion").parameter("energy_density"))
    grid = cand.grid(4)
    high = cand.parameter.high
    assert grid.tolist() == [0.0, high / 8, high / 4, high / 2, high]
    friction = load_extension("kinetic_friction")
    grid = Candidate(friction, friction.parameter("kinetic_ratio")).grid(3)
    assert grid[-1] == 1.0 and grid[0] == pytest.approx(0.05) and grid[-2] == pytest.approx(1 - 0.95 / 4)


def test_interpolated_fit_recovers_the_parameter_of_a_monotone_response():
    theta = np.array([0.0, 0.125, 0.25, 0.5, 1.0])
    speeds = np.array([0.5, 1.0, 2.0, 4.0])
    truth = lambda t: 0.35 * np.maximum(speeds, 1.0) ** (-t)  # noqa: E731
    table = ResponseTable(theta, np.array([truth(t) for t in theta]))
    y = truth(0.3)
    value, chi2 = fit(table, y, np.full(4, 1e-4), np.arange(4))
    assert value == pytest.approx(0.3, abs=0.01) and chi2 < 0.05


def fake_impact(scene, scene_params, material, output_dir, *, seed, rayleigh_fraction, solver, device):
    """Analytic stand-in for the impact scene: cohesion and speed-dependent restitution lower the
    restitution by the same amount at every speed; only cohesion lengthens the contact."""
    ext = material.get("extensions", {})
    c = ext.get("cohesion", {}).get("energy_density", 0.0) / 1e4
    a = ext.get("speed_restitution", {}).get("speed_exponent", 0.0)
    v = scene_params["impact_speed_m_s"]
    return {"complete": True, "restitution_measured": 0.35 - 0.5 * c - 0.2 * a,
            "contact_duration_s": 3e-3 * (1 + c) * v ** -0.2, "max_overlap_m": 1e-4 * v}


def test_two_causes_with_one_fingerprint_are_reported_indistinguishable_with_the_separating_measurement(tmp_path):
    rng = np.random.default_rng(1)
    rows = tuple(MeasuredCondition(f"impact_{v:g}", "impact", "restitution_measured", 0.25 + rng.normal(0, 0.003),
                                   0.01, 10, {"impact_speed_m_s": v}, "analytic test")
                 for v in (0.5, 1.0, 2.0, 3.0))
    with ConditionRunner(BASE, ResultStore(tmp_path / "s.sqlite"), n_jobs=1, run_fn=fake_impact,
                         output_dir=tmp_path) as runner:
        result = diagnose(Dataset(rows, name="analytic"), BASE, runner,
                          DiagnosisSettings(candidates=("cohesion", "speed_restitution"), replicates=2),
                          log=lambda *a: None)
    assert result["cause"] in ("cohesion", "speed_restitution") and result["ambiguity"]
    assert sorted(result["ambiguity"]["candidates"]) == ["cohesion", "speed_restitution"]
    best = result["ambiguity"]["separating"][0]["best"]
    assert best["scene"] == "impact" and best["observable"] == "contact_duration_s"
    assert best["standardised_difference"] > 2
    assert "cannot be told apart" in result["verdict"] and "contact_duration_s" in result["verdict"]
    assert math.isclose(result["fitted"].get("energy_density", 2e3), 2e3, rel_tol=0.1) or \
        math.isclose(result["fitted"].get("speed_exponent", 0.5), 0.5, rel_tol=0.1)

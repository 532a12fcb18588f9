"""Multi-fidelity diagnosis (fjfsim/diagnosis/fidelity.py) on a closed-form groove and heap whose cheap twin is
less sensitive than the data's size (tests/analytic_scenes.py ``sized``): data measured at the lab's sizes
(the default 300-fruit groove at five inclines, a 400-fruit heap) with kinetic friction hidden."""

import numpy as np
import pytest

from analytic_scenes import sized
from fjfsim.diagnosis import ConditionRunner, DiagnosisSettings, diagnose
from fjfsim.diagnosis import fidelity
from fjfsim.diagnosis.fidelity import twin_parameters
from fjfsim.diagnosis.synthetic import ConditionTemplate, shipped_material, synthetic_dataset
from fjfsim.runs.measured import MeasuredCondition
from fjfsim.runs.store import ResultStore

BASE = shipped_material("paper_calibrated")
TWINS = {"groove": {"n_particles": 100, "chute_length_m": 0.6, "reservoir_length_m": 0.2},
         "repose": {"n_particles": 200}}
LAB = (ConditionTemplate("heap", "repose", "angle_of_repose_deg", 1.5, 3, {"n_particles": 400}),
       *(ConditionTemplate(f"groove_{a}", "groove", "mass_flow_rate_kg_s", 0.03, 3, {"incline_deg": float(a)})
         for a in (15, 20, 25, 30, 35)))
QUIET = {"log": lambda *a: None}


def _diagnose(tmp_path, fidelity, hidden=0.8, noise_seed=4):
    settings = DiagnosisSettings(use=(), candidates=("kinetic_friction",), fidelity=fidelity,
                                 separation={"scenes": ["groove"]})
    with ConditionRunner(BASE, ResultStore(tmp_path / "s.sqlite"), n_jobs=1, run_fn=sized, output_dir=tmp_path) as r:
        data = synthetic_dataset(r, LAB, {"kinetic_friction": hidden}, noise_seed=noise_seed, replicates=3,
                                 provenance="analytic")
        sized.calls.clear()
        result = diagnose(data, BASE, r, settings, **QUIET)
    return result, list(sized.calls)


def test_a_row_is_twinned_only_when_it_asks_for_twice_the_twins_fruit():
    rows = [MeasuredCondition("g300", "groove", "mass_flow_rate_kg_s", 1.0, 0.05, 3, {}),
            MeasuredCondition("g150", "groove", "mass_flow_rate_kg_s", 1.0, 0.05, 3, {}),
            MeasuredCondition("h400", "repose", "angle_of_repose_deg", 20.0, 1.0, 3, {}),
            MeasuredCondition("h300", "repose", "angle_of_repose_deg", 20.0, 1.0, 3, {})]
    params = [{"n_particles": 300, "chute_length_m": 1.0, "incline_deg": 25.0}, {"n_particles": 150},
              {"n_particles": 400, "cylinder_inner_diameter_m": 0.16}, {"n_particles": 300}]
    sim, twinned = twin_parameters(rows, params, TWINS)
    assert twinned.tolist() == [True, False, True, False]
    assert sim[0] == {"n_particles": 100, "chute_length_m": 0.6, "reservoir_length_m": 0.2, "incline_deg": 25.0}
    assert sim[2] == {"n_particles": 200, "cylinder_inner_diameter_m": 0.16}
    assert sim[1] == params[1]


def test_lab_size_data_are_diagnosed_on_cheap_twins_and_checked_at_their_size(tmp_path):
    """The hidden kinetic ratio 0.8 is named with an interval that holds it; every candidate run is on the twin
    (no range end at the lab's size: only the base model and the fit's check run at 300 and 400 fruit); the
    twin's sensitivity is measured at the fit (the groove's 1.5 at the steep inclines, where the change is
    resolved); the check at the data's size fits."""
    result, calls = _diagnose(tmp_path, TWINS)
    assert result["cause"] == "kinetic_friction"
    (cause,) = result["causes"]
    lo, hi = cause["interval"]["kinetic_ratio"]
    assert lo <= 0.8 <= hi and hi - lo < 0.15
    lab = [(s, n, r) for s, n, r in calls if n in (300.0, 400.0)]
    ratios_at_lab = {r for _, _, r in lab}
    assert len(ratios_at_lab) <= 2 + fidelity.CHECK_ROUNDS  # the base (1.0), each round's point, the last refit
    assert 1.0 in ratios_at_lab and min(ratios_at_lab) < 0.9
    assert sum(1 for s, n, r in calls if n in (100.0, 200.0)) > 2 * len(lab)  # the candidates ran on the twins
    check = result["at_data_size"]
    assert check["goodness_of_fit"]["p"] > 0.01
    # the selection measured the twins' sensitivity at its first cause, before deciding whether the model fits
    assert result["steps"][0]["checked_at_size"]["values"][0] == pytest.approx(0.8, abs=0.07)
    slopes = {c["name"]: c for c in check["conditions"]}
    measured = [c["slope"] for c in slopes.values() if c["slope_measured"] and c["name"].startswith("groove")]
    assert measured and all(1.1 < b < 2.1 for b in measured)
    assert "Checked at the data's size" in result["verdict"]
    table = {c["name"]: c for c in result["conditions"]}
    assert table["groove_25"]["twin"] == TWINS["groove"] and table["heap"]["twin"] == {"n_particles": 200}
    # the table states the base model at the data's size, and its chi^2 terms are the ones the selection used
    assert result["goodness_of_fit"]["chi2"] == pytest.approx(sum(c["chi2"] for c in table.values()), rel=1e-9)
    assert result["steps"][0]["chi2_before"] >= 0
    for c in table.values():
        assert c["residual"] == pytest.approx(c["measured_mean"] - c["simulated_mean"], rel=1e-12)


def test_without_the_twins_sensitivity_the_fit_would_be_biased(tmp_path, monkeypatch):
    """The mutant that keeps b = 1 (the twin's offset only) fits the ratio where the less sensitive twin needs it
    (about 1 - 1.5 x 0.2 = 0.7) and its interval misses the hidden 0.8: the measured sensitivity is what
    makes the twin's fit the data's."""
    from fjfsim.diagnosis import fidelity

    monkeypatch.setattr(fidelity, "SLOPE_RANGE", (1.0, 1.0))
    result, _ = _diagnose(tmp_path, TWINS)
    cause = next(c for c in result["causes"] if c["name"] == "kinetic_friction") if result["causes"] else None
    assert cause is None or not (cause["interval"]["kinetic_ratio"][0] <= 0.8 <= cause["interval"]["kinetic_ratio"][1])


def test_no_twins_diagnoses_every_row_at_its_own_size(tmp_path):
    result, calls = _diagnose(tmp_path, {})
    assert {n for _, n, _ in calls} == {300.0, 400.0}
    assert result["at_data_size"] is None and result["cause"] == "kinetic_friction"


def test_a_twin_that_cannot_be_simulated_leaves_its_row_at_its_own_size(tmp_path):
    """A twin whose every run fails (a heap too small to stand) is no twin: the row runs at its own size and the
    diagnosis goes on (the groove rows keep their twins)."""
    def no_small_heap(scene, p, material, output_dir, **kw):
        if scene == "repose" and p["n_particles"] < 300:
            return {"complete": False, "error": "not a heap: the fruit lie one layer deep"}
        return sized(scene, p, material, output_dir, **kw)

    settings = DiagnosisSettings(use=(), candidates=("kinetic_friction",), fidelity=TWINS,
                                 separation={"scenes": ["groove"]})
    with ConditionRunner(BASE, ResultStore(tmp_path / "s.sqlite"), n_jobs=1, run_fn=no_small_heap,
                         output_dir=tmp_path) as r:
        data = synthetic_dataset(r, LAB, {"kinetic_friction": 0.8}, noise_seed=4, replicates=3, provenance="analytic")
        result = diagnose(data, BASE, r, settings, **QUIET)
    table = {c["name"]: c for c in result["conditions"]}
    assert "twin" not in table["heap"] and table["heap"]["simulated_mean"] is not None
    assert table["groove_25"]["twin"] == TWINS["groove"]
    assert result["cause"] == "kinetic_friction" and result["failed_conditions"] == []

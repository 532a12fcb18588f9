"""The diagnosis names an effect hidden in simulated "measurements" and says nothing for noise alone.

Each dataset is simulated with one model extension switched on at a non-neutral value (or none: the
null dataset), plus seeded measurement noise; the diagnosis gets only the base material and the
data (rows carry no hint of the hidden effect) and tests every registered extension. All datasets
share one result store, so the candidates' grids are simulated once for all of them.
"""

from pathlib import Path

import pytest
import yaml

from fjfsim.calibration.store import ResultStore
from fjfsim.diagnosis import ConditionRunner, DiagnosisSettings, diagnose
from fjfsim.diagnosis.synthetic import DEMO_CONDITIONS, shipped_material, synthetic_dataset

ROOT = Path(__file__).resolve().parents[1]
BASE = shipped_material("paper_calibrated")
SOLVER = {k: v for k, v in yaml.safe_load((ROOT / "configs" / "config.yaml").read_text())["solver"].items()}
RAYLEIGH = yaml.safe_load((ROOT / "configs" / "config.yaml").read_text())["timestep"]["rayleigh_fraction"]

HIDDEN = {
    "cohesion": ("cohesion", 2.0e3),
    "kinetic_friction": ("kinetic_friction", 0.8),
    "speed_restitution": ("speed_restitution", 0.25),
    "epsd_rolling": ("epsd_rolling", 10.0),
    "null": None,
}
NOISE_SEED = 11


@pytest.fixture(scope="session")
def runner(tmp_path_factory):
    store = ResultStore(tmp_path_factory.mktemp("diagnosis") / "results.sqlite")
    with ConditionRunner(BASE, store, n_jobs=2, rayleigh_fraction=RAYLEIGH, solver=SOLVER,
                         output_dir=tmp_path_factory.mktemp("diagnosis_runs")) as r:
        yield r


@pytest.fixture(scope="session")
def diagnoses(runner):
    """Each case's verdict, computed once (the order makes the first one pay for the shared grids)."""
    cache = {}

    def get(case):
        if case not in cache:
            data = synthetic_dataset(runner, DEMO_CONDITIONS, HIDDEN[case], noise_seed=NOISE_SEED,
                                     provenance="synthetic test data")
            text = repr(data)
            assert HIDDEN[case] is None or HIDDEN[case][0] not in text  # nothing in the data names the answer
            cache[case] = diagnose(data, BASE, runner, DiagnosisSettings(), log=lambda *a: None)
        return cache[case]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in HIDDEN if c != "null"])
def test_hidden_effect_is_named_and_the_extended_model_halves_the_held_out_error(diagnoses, case):
    result = diagnoses(case)
    assert result["cause"] == case, result["verdict"]
    assert result["gain_pct"] >= 50.0, result["verdict"]
    assert result["error_after"] <= 0.5 * result["error_before"]
    assert result["goodness_of_fit"]["p"] < 0.05  # the base model is visibly wrong
    named = next(c for c in result["candidates"] if c["name"] == case)
    assert named["significant"] and named["f_test"]["p"] < named["p_threshold"]
    assert [c["name"] for c in result["candidates"]][0] == case  # the best score


@pytest.mark.slow
def test_noise_alone_yields_no_cause(diagnoses):
    result = diagnoses("null")
    assert result["cause"] is None, result["verdict"]
    assert result["gain_pct"] == 0.0 and result["error_after"] == result["error_before"]
    assert "no significant discrepancy" in result["verdict"]
    assert not any(c["significant"] for c in result["candidates"])


@pytest.mark.slow
def test_cohesion_fit_recovers_the_hidden_energy_density_and_deterministic_conditions_run_once_per_grid_point(diagnoses):
    result = diagnoses("cohesion")
    fitted = result["fitted"]["energy_density"]
    assert 1.0e3 < fitted < 4.0e3
    assert all(c["deterministic"] and c["simulated_sd"] == 0.0 for c in result["conditions"])
    incline = next(g for g in result["patterns"] if g["scene"] == "incline")
    assert incline["systematic_offset"] and incline["mean_residual"] < 0  # sliding slower than the base model


@pytest.mark.slow
def test_later_datasets_with_the_same_conditions_reuse_the_candidates_simulations(diagnoses):
    first = diagnoses("cohesion")["simulations"]
    later = diagnoses("null")["simulations"]
    assert later["new"] < 0.1 * first["distinct"]


@pytest.mark.slow
def test_cli_diagnoses_the_shipped_demo_and_writes_json_markdown_and_plots(runner, diagnoses, tmp_path):
    import json
    import subprocess
    import sys

    diagnoses("cohesion")  # the shared store then holds the demo's grids
    run_dir = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "fjfsim.cli", "task=diagnose", "data=demo_synthetic",
                           f"diagnosis.store={runner.store.path}", f"hydra.run.dir={run_dir}"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((run_dir / "diagnosis.json").read_text())
    assert {"cause", "candidates", "error_before", "error_after", "gain_pct", "conditions", "goodness_of_fit",
            "patterns", "ambiguity"} <= set(result)
    assert result["cause"] == "cohesion" and result["dataset"]["synthetic"]
    assert {c["name"] for c in result["candidates"]} >= {"cohesion", "kinetic_friction", "epsd_rolling",
                                                          "speed_restitution"}
    assert all({"name", "score", "fitted"} <= set(c) for c in result["candidates"])
    report = (run_dir / "diagnosis.md").read_text()
    assert "SYNTHETIC DATA" in report and "## Candidate causes" in report
    for png in ("conditions.png", "residuals.png", "candidates.png"):
        assert (run_dir / png).stat().st_size > 1000 and f"]({png})" in report
    assert result["simulations"]["new"] < 0.2 * result["simulations"]["distinct"]

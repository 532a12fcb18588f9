"""tools/calibrate_full.py: the full-scale demonstration's command lines and its summary, on a synthetic
simulator (the DEM run itself takes hours)."""

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from fjfsim.runs.batch import Observable
from fjfsim.calibration import report
from fjfsim.calibration.bayesian import BayesSettings, Fidelity, bayes
from fjfsim.runs.factors import shipped_factors
from fjfsim.calibration.paper_workflow import paper
from fjfsim.calibration.simulator import Simulator
from fjfsim.calibration.synthetic import SyntheticSimulator
from fjfsim.calibration.target import load_targets
from fjfsim.shipped import shipped_config

spec = importlib.util.spec_from_file_location("calibrate_full", Path(__file__).parents[1] / "tools" / "calibrate_full.py")
tool = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tool)


def test_the_full_run_is_two_calibrate_tasks_on_both_cores_sharing_one_store(tmp_path):
    args = SimpleNamespace(simulator="scene", store=tmp_path / "s.sqlite", n_jobs=2, out=tmp_path, overrides=["x=1"])
    paper_cmd, bayes_cmd = tool.command("paper", args, []), tool.command("bayes", args, ["y=2"])
    for cmd in (paper_cmd, bayes_cmd):
        assert cmd[2:4] == ["fjfsim.cli", "task=calibrate"] and "+scene=repose" in cmd
        assert f"calibration.store={tmp_path / 's.sqlite'}" in cmd and "calibration.n_jobs=2" in cmd
    assert "calibration/fidelities=repose_small_full" in bayes_cmd and bayes_cmd[-2:] == ["x=1", "y=2"]
    assert not any("fidelities" in c for c in paper_cmd)


def test_summary_per_strategy_with_the_verification_and_the_ratio(tmp_path):
    (target,) = load_targets("paper", 0.5, 0.0)
    material = shipped_config("material/paper_calibrated")
    synthetic = SyntheticSimulator(small_heap_offset_deg=-3.0, small_heap_noise_factor=2.0)
    full = Observable("repose", "angle_of_repose_deg", {"n_particles": 2000}, "full")
    small = Observable("repose", "angle_of_repose_deg", {"n_particles": 300}, "small")
    results = {
        "paper": paper(Simulator(material, full, run_fn=synthetic, n_jobs=1), shipped_factors(), target),
        "bayes": bayes(Simulator(material, [small, full], run_fn=synthetic, n_jobs=1), shipped_factors(), target,
                       fidelities=[Fidelity("small", 0.15), Fidelity("full")], settings=BayesSettings(n_init=8)),
    }
    rows = {}
    for name, result in results.items():
        report.write(result | {"synthetic": True}, tmp_path / name, "material")
        rows[name] = tool.summarise(json.loads((tmp_path / name / "calibration.json").read_text()), 60.0, 0, "cmd")
    summary = tool.write_summary(rows, SimpleNamespace(out=tmp_path))
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written == json.loads(json.dumps(summary))
    for name, row in written["strategies"].items():
        for key in ("simulations", "wall_s", "verified_mean_deg", "verified_sd_deg", "target_deg", "tolerance_deg",
                    "met"):
            assert row[key] is not None, (name, key)
        assert row["target_deg"] == 29.85 and "assumed" in row["measurement"]
        assert row["met"] == results[name]["verification"]["met"]
        assert (tmp_path / name / "material.yaml").read_text().count("timestep.rayleigh_fraction=") == 1
    by = written["strategies"]["bayes"]["simulations_by_fidelity"]
    paper_full = results["paper"]["simulations"]["used"]  # every one of the paper workflow's runs a full heap
    assert by["small"] >= 8 and written["strategies"]["paper"]["simulations_by_fidelity"] == {"full": paper_full}
    cost = written["strategies"]["bayes"]["cost_full_heaps"]
    assert cost == by["full"] + 0.15 * by["small"]
    assert written["bayes_over_paper"]["cost_full_heaps"] == cost / paper_full
    assert (tmp_path / "summary.png").stat().st_size > 0 and "SYNTHETIC" in (tmp_path / "summary.md").read_text()


def test_a_stopped_paper_workflow_gives_no_ratio_and_says_why(tmp_path):
    row = {"verified_mean_deg": None, "met": False, "wall_s": 100.0, "target_deg": 29.85, "tolerance_deg": 0.5,
           "confidence": 0.9, "measurement": "m", "simulations": 13, "simulations_by_fidelity": {"full": 13},
           "cost_full_heaps": 13, "stopped": "screening analysis failed after 6 failed runs", "synthetic": False,
           "p_within": None, "tolerance_allowed_deg": None, "statement": None, "command": "c"}
    bayes_row = row | {"verified_mean_deg": 29.5, "verified_sd_deg": 2.7, "verification_seeds": 10, "met": False,
                       "p_within": 0.4, "tolerance_allowed_deg": 1.9, "interval_confidence": 0.9, "stopped": None}
    summary = tool.write_summary({"paper": row, "bayes": bayes_row}, SimpleNamespace(out=tmp_path))
    assert summary["bayes_over_paper"] is None
    assert summary["goals"]["verified_with_at_most_a_third_of_the_papers_simulations"] is None
    assert "screening analysis failed" in summary["goals"]["why_not_judged"]
    assert "No ratio of simulations: the paper's workflow stopped" in (tmp_path / "summary.md").read_text()


class StandIn:
    """A repose scene answering ``level`` + a seed's small scatter, whatever the material."""

    def __init__(self, level):
        self.level, self.seeds = level, []

    def check(self, scene, params):
        pass

    def __call__(self, scene, params, material, output_dir=None, *, seed=0, **_):
        self.seeds.append(int(seed))
        return {"scene": scene, "seed": int(seed), "complete": True,
                "angle_of_repose_deg": self.level + 0.1 * (seed % 3 - 1)}


def calibrated(met: bool) -> dict:
    """A calibration result as calibration.json holds it (what --check reads), seeds 0-19 used."""
    return {"observable": {"scene": "repose", "key": "angle_of_repose_deg", "scene_params": {}, "name": "full"},
            "material": shipped_config("material/paper_calibrated"), "rayleigh_fraction": 0.11,
            "optimum": {"actual": {"fjf.poisson": 0.3}},
            "target": {"observable": "angle_of_repose_deg", "value": 29.85, "tolerance": 0.5, "sd": 1.0, "n": 3,
                       "confidence": 0.9},
            "phases": {"initial_design": {"seeds": [[0, 1], [2, 3]]}, "iterations": [{"seeds": [19]}]},
            "verification": {"met": met, "tolerance_allowed": 0.5 if met else 1.9, "seeds": list(range(10))}}


def test_the_independent_check_runs_the_material_at_seeds_no_calibration_used(tmp_path):
    row = {"verified_mean_deg": 29.7}
    for name, met in (("bayes", True), ("paper", False)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "calibration.json").write_text(json.dumps(calibrated(met)))
    near = StandIn(29.85 + 0.3)
    rows = tool.check_all({"bayes": dict(row), "paper": dict(row), "stopped": {"verified_mean_deg": None}},
                          SimpleNamespace(out=tmp_path, store=None, n_jobs=1), run_fn=near)
    assert sorted(set(near.seeds)) == [20, 21, 22, 23, 24]  # the next 5 after the largest used (19)
    check = rows["bayes"]["independent_check"]
    assert check["seeds"] == [20, 21, 22, 23, 24] and check["completed"] == 5
    assert check["mean_deg"] == pytest.approx(29.85 + 0.3)  # seeds 20-24 scatter by 0.1 x (1, -1, 0, 1, -1)
    assert check["sd_deg"] == pytest.approx(0.1 * (4 / 4) ** 0.5)
    assert check["within_tolerance"] and check["claimed_tolerance_deg"] == 0.5
    assert rows["paper"]["independent_check"]["claimed_tolerance_deg"] == 1.9  # not met: what it showed
    assert rows["stopped"].get("independent_check") is None  # no material, nothing to check
    far = tool.independent_check(calibrated(True), [20, 21, 22, 23, 24], StandIn(29.85 + 0.7))
    assert not far["within_tolerance"]
    assert tool.independent_check(calibrated(False), [20, 21, 22, 23, 24], StandIn(29.85 + 0.7))["within_tolerance"]
    with pytest.raises(ValueError, match=r"seeds \[19\] were used in the calibration"):
        tool.independent_check(calibrated(True), [19, 20, 21, 22, 23], near)
    only_paper = StandIn(29.85)
    rows = tool.check_all({"bayes": dict(row), "paper": dict(row)}, SimpleNamespace(out=tmp_path, store=None, n_jobs=1),
                          run_fn=only_paper, only=["paper"])
    assert rows["paper"]["independent_check"]["seeds"] == [20, 21, 22, 23, 24] and len(only_paper.seeds) == 5
    assert rows["bayes"].get("independent_check") is None  # not asked for


def test_summary_names_the_observable_and_the_independent_check(tmp_path):
    check = {"seeds": [20, 21, 22, 23, 24], "mean_deg": 29.9, "sd_deg": 2.1, "completed": 5, "within_tolerance": True,
             "claimed_tolerance_deg": 1.88, "interval_deg": [28.0, 31.8], "interval_confidence": 0.9}
    row = {"verified_mean_deg": 29.5, "verified_sd_deg": 2.7, "verification_seeds": 10, "met": False, "wall_s": 100.0,
           "target_deg": 29.85, "tolerance_deg": 0.5, "confidence": 0.9, "measurement": "m", "simulations": 29,
           "simulations_by_fidelity": {"full": 29}, "cost_full_heaps": 29, "stopped": None, "synthetic": False,
           "p_within": 0.4, "tolerance_allowed_deg": 1.9, "interval_confidence": 0.9, "statement": "s", "command": "c",
           "observable": "angle_of_repose_deg", "independent_check": check}
    tool.write_summary({"bayes": row, "paper": row | {"independent_check": None}}, SimpleNamespace(out=tmp_path))
    written = json.loads((tmp_path / "summary.json").read_text())["strategies"]
    assert written["bayes"]["independent_check"] == check and written["paper"]["independent_check"] is None
    assert written["bayes"]["observable"] == "angle_of_repose_deg"
    text = (tmp_path / "summary.md").read_text()
    assert "seeds 20-24: 29.90 +/- 2.10 (5 of 5 completed), within the claimed +/- 1.88" in text
    assert "not run (`tools/calibrate_full.py --check`)" in text


def test_a_factor_level_moved_from_the_papers_table_2_and_a_scene_setting_are_named_as_deviations():
    factors = [f | {} for f in json.loads(json.dumps([
        {"label": "A", "path": "fjf.poisson", "low": 0.2, "high": 0.49},
        {"label": "B", "path": "fjf.shear_modulus", "low": 1.0e5, "high": 9.0e5}]))]
    found = tool.design_deviations({"factors": factors}, "fjfsim task=calibrate scene.fill=place calibration.n_jobs=2")
    assert found == ["A (fjf.poisson) high level 0.49 instead of the paper's 0.5",  # the engine's open interval
                     "B (fjf.shear_modulus) low level 100000 instead of the paper's 30000", "scene setting scene.fill=place"]
    factors[0]["high"], factors[1]["low"] = 0.5, 3.0e4
    assert tool.design_deviations({"factors": factors}, "fjfsim task=calibrate") == []


def test_strategies_on_different_engines_or_scenes_give_no_ratio_and_say_why(tmp_path):
    row = {"verified_mean_deg": 29.6, "verified_sd_deg": 1.8, "verification_seeds": 5, "met": True, "wall_s": 100.0,
           "target_deg": 29.85, "tolerance_deg": 2.75, "confidence": 0.9, "measurement": "m", "simulations": 40,
           "simulations_by_fidelity": {"full": 40}, "cost_full_heaps": 40, "stopped": None, "synthetic": False,
           "p_within": 0.9, "tolerance_allowed_deg": 1.5, "interval_confidence": 0.9, "statement": "s", "command": "c",
           "fjfsim_version": "0.3.1", "rayleigh_fraction": 0.22, "design_deviations": ["scene setting scene.fill=place"]}
    bayes_row = row | {"simulations": 12, "cost_full_heaps": 8.0, "simulations_by_fidelity": {"small": 10, "full": 6.5}}
    same = tool.write_summary({"paper": row, "bayes": bayes_row}, SimpleNamespace(out=tmp_path))
    assert same["bayes_over_paper"]["cost_full_heaps"] == pytest.approx(8.0 / 40)
    for change, words in (({"fjfsim_version": "0.2.0"}, "different or unrecorded engines"),
                          ({"fjfsim_version": None}, "unknown"),
                          ({"rayleigh_fraction": 0.11}, "different time steps"),
                          ({"tolerance_deg": 1.22}, "verified to different tolerances"),
                          ({"confidence": 0.0}, "verified to different tolerances"),
                          ({"design_deviations": []}, "different designs or scenes")):
        summary = tool.write_summary({"paper": row, "bayes": bayes_row | change}, SimpleNamespace(out=tmp_path))
        assert summary["bayes_over_paper"] is None, change
        assert words in summary["goals"]["why_not_judged"]
        assert summary["goals"]["verified_with_at_most_a_third_of_the_papers_simulations"] is None
        assert "No ratio of simulations" in (tmp_path / "summary.md").read_text()


def test_strategies_verified_to_different_tolerances_are_reported_each_with_its_own(tmp_path):
    row = {"verified_mean_deg": 28.4, "verified_sd_deg": 0.3, "verification_seeds": 5, "met": True, "wall_s": 100.0,
           "target_deg": 29.85, "tolerance_deg": 2.75, "confidence": 0.9, "measurement": "m", "simulations": 34,
           "simulations_by_fidelity": {"full": 34}, "cost_full_heaps": 34, "stopped": None, "synthetic": False,
           "p_within": 1.0, "tolerance_allowed_deg": 1.78, "interval_confidence": 0.9, "statement": "s", "command": "c"}
    summary = tool.write_summary({"paper": row, "bayes": row | {"tolerance_deg": 1.22}}, SimpleNamespace(out=tmp_path))
    assert summary["tolerance_deg"] == {"paper": 2.75, "bayes": 1.22}
    assert "+/- 2.75 (paper) / 1.22 (bayes)" in (tmp_path / "summary.md").read_text()
    assert tool.write_summary({"paper": row}, SimpleNamespace(out=tmp_path))["tolerance_deg"] == 2.75


def test_a_calibration_resumed_from_its_store_counts_its_simulations_own_wall_time(tmp_path):
    """Re-summarised from a full store the invocation takes seconds; the elapsed time is the heaps' recorded wall
    time over the cores, and the 4 h goal and the wall ratio are judged on it."""
    row = {"verified_mean_deg": 29.6, "verified_sd_deg": 1.0, "verification_seeds": 14, "met": True, "wall_s": 5.0,
           "target_deg": 29.85, "tolerance_deg": 1.22, "confidence": 0.9, "measurement": "m", "simulations": 40,
           "simulations_by_fidelity": {"full": 40}, "cost_full_heaps": 40, "stopped": None, "synthetic": False,
           "p_within": 0.9, "tolerance_allowed_deg": 1.0, "interval_confidence": 0.9, "statement": "s", "command": "c",
           "fjfsim_version": "0.3.1", "rayleigh_fraction": 0.22, "design_deviations": [], "simulations_from_store": 40,
           "simulation_wall_s": 10.0 * 3600, "n_jobs": 2}
    assert tool.elapsed_s(row) == 5.0 * 3600 and tool.elapsed_s(row | {"simulation_wall_s": None}) == 5.0
    assert tool.elapsed_s(row | {"wall_s": 6.0 * 3600}) == 6.0 * 3600  # never less than the invocation's own
    paper = row | {"simulation_wall_s": 20.0 * 3600, "met": True}
    summary = tool.write_summary({"paper": paper, "bayes": row}, SimpleNamespace(out=tmp_path))
    assert summary["goals"]["verified_within_4_h"] is False  # 5 h on 2 cores, though this invocation took 5 s
    assert summary["bayes_over_paper"]["wall"] == pytest.approx(0.5)
    assert tool.write_summary({"paper": paper, "bayes": row | {"simulation_wall_s": 7.0 * 3600}},
                              SimpleNamespace(out=tmp_path))["goals"]["verified_within_4_h"] is True
    assert "the simulations' own 7.00 h on 2 core(s)" in (tmp_path / "summary.md").read_text()


def test_summary_links_the_material_file_the_run_wrote_and_labels_an_unverified_one(tmp_path):
    """A rerun into the same --out finds the earlier material.yaml there and writes material_2.yaml (a report never
    replaces a file): the summary links the new file, not the stale one, and an unverified closest point says so."""
    (target,) = load_targets("paper", 2.75, 0.9)
    material = shipped_config("material/paper_calibrated")
    full = Observable("repose", "angle_of_repose_deg", {"n_particles": 2000}, "full")
    result = paper(Simulator(material, full, run_fn=SyntheticSimulator(), n_jobs=1), shipped_factors(), target)
    (tmp_path / "paper").mkdir()
    (tmp_path / "paper" / "material.yaml").write_text("# an earlier run's material\n")
    report.write(result | {"synthetic": True}, tmp_path / "paper", "material")
    row = tool.summarise(json.loads((tmp_path / "paper" / "calibration.json").read_text()), 60.0, 0, "cmd")
    assert row["material_file"] == "material_2.yaml"
    tool.write_summary({"paper": row}, SimpleNamespace(out=tmp_path))
    text = (tmp_path / "summary.md").read_text()
    assert "(paper/material_2.yaml)" in text and "(paper/material.yaml)" not in text
    tool.write_summary({"paper": row | {"met": False}}, SimpleNamespace(out=tmp_path))
    assert "closest point (NOT verified, not a calibrated material): [paper/material_2.yaml]" in (
        tmp_path / "summary.md").read_text()


def test_a_strategy_that_writes_no_report_is_never_summarised_from_an_earlier_runs(tmp_path, monkeypatch):
    (tmp_path / "paper").mkdir()
    (tmp_path / "paper" / "calibration.json").write_text(json.dumps({"an": "earlier run"}))
    monkeypatch.setattr(tool.subprocess, "run", lambda *a, **k: SimpleNamespace(returncode=1, stdout="", stderr="boom"))
    args = SimpleNamespace(simulator="scene", store=tmp_path / "s.sqlite", n_jobs=1, out=tmp_path, overrides=[])
    with pytest.raises(SystemExit, match="wrote no calibration.json"):
        tool.run_strategy("paper", args, [])

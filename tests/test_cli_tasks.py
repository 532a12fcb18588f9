"""The calibrate and paper_tables tasks: config composition and end-to-end CLI runs (synthetic simulator)."""

import json
import os
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

from fjfsim.scenes import available_scenes
from shipped import composed


def test_calibrate_defaults_to_the_paper_workflow_and_multi_needs_a_data_file():
    assert composed("task=calibrate").calibration.name == "paper"
    assert "calibration" not in composed()  # task=simulate has no calibration section
    cfg = composed("task=calibrate", "calibration=multi")
    assert OmegaConf.is_missing(cfg.calibration, "data_file")


def test_calibrate_bayes_with_the_repose_scene_composes():
    assert "repose" in available_scenes()  # the built-in scenes are registered (entry points of the install)
    cfg = composed("task=calibrate", "calibration=bayes", "+scene=repose")
    assert cfg.scene.name == "repose" and cfg.calibration.observable == "angle_of_repose_deg"
    assert cfg.scene.sizes.length_mean_m > 0  # the scene's config, not the bare string "repose"


def fjfsim(*args, cwd, env=None):
    return subprocess.run([sys.executable, "-m", "fjfsim.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120, env=env)


def test_cli_paper_tables_writes_json(tmp_path):
    out = tmp_path / "run"
    done = fjfsim("task=paper_tables", f"hydra.run.dir={out}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "paper_tables.json").read_text())
    assert {"plackett_burman", "steepest_ascent", "central_composite"} <= set(results)
    assert (out / "paper_tables.md").exists()


def test_cli_calibrate_writes_report_and_a_material_config_that_material_selects(tmp_path):
    out, configs = tmp_path / "run", tmp_path / "my_configs"
    done = fjfsim("task=calibrate", "calibration=paper", "+scene.name=repose", "calibration.simulator=synthetic",
                  "calibration.n_jobs=1", f"calibration.store={tmp_path / 'store.sqlite'}",
                  f"calibration.material_dir={configs / 'material'}", f"hydra.run.dir={out}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    result = json.loads((out / "calibration.json").read_text())
    assert result["strategy"] == "paper" and result["synthetic"] and result["simulations"]["used"] > 30
    assert {"screening", "steepest_ascent", "ccd"} <= set(result["phases"]) and result["verification"]["completed"] == 5
    assert {"screening_effects.png", "steepest_ascent.png", "ccd_response_surface.png"} <= set(result["figures"])
    report = (out / "calibration.md").read_text()
    assert "## 1. Plackett-Burman screening" in report and "## Verification at the optimum" in report
    assert (out / "calibrated_paper.yaml").exists()
    # The written material is a config that material=<name> selects.
    shown = fjfsim("--config-dir", str(configs), "material=calibrated_paper", "--cfg", "job", cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    poisson = OmegaConf.create(shown.stdout).material.fjf.poisson
    assert poisson == pytest.approx(result["optimum"]["actual"]["fjf.poisson"])


def test_a_calibrated_material_is_selected_by_name_without_config_dir(tmp_path, monkeypatch):
    from fjfsim.config_search import USER_CONFIG_ENV

    xdg = tmp_path / "xdg"
    env = {k: v for k, v in os.environ.items() if k != USER_CONFIG_ENV} | {"XDG_CONFIG_HOME": str(xdg)}
    monkeypatch.delenv(USER_CONFIG_ENV, raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(xdg))
    out = tmp_path / "run"
    done = fjfsim("task=calibrate", "calibration=bayes", "+scene.name=repose", "calibration.simulator=synthetic",
                  "calibration.n_jobs=1", "calibration.store=null", "calibration.material_name=my_fjf",
                  f"hydra.run.dir={out}", cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    written = xdg / "fjfsim" / "material" / "my_fjf.yaml"  # the default user config folder, per user
    assert written.exists() and "fjfsim material=my_fjf" in done.stdout
    optimum = json.loads((out / "calibration.json").read_text())["optimum"]["actual"]
    monkeypatch.chdir(tmp_path)
    material = composed("material=my_fjf").material
    for path, value in optimum.items():
        assert OmegaConf.select(material, path) == pytest.approx(value)
    assert material.steel.shear_modulus == composed().material.steel.shear_modulus  # the rest: the base material
    # $FJFSIM_CONFIG_DIR names another user folder
    elsewhere = tmp_path / "elsewhere"
    done = fjfsim("task=calibrate", "calibration=bayes", "+scene.name=repose", "calibration.simulator=synthetic",
                  "calibration.n_jobs=1", "calibration.store=null", "calibration.material_name=their_fjf",
                  f"hydra.run.dir={out}", cwd=tmp_path, env=env | {USER_CONFIG_ENV: str(elsewhere)})
    assert done.returncode == 0, done.stderr
    assert (elsewhere / "material" / "their_fjf.yaml").exists()
    monkeypatch.setenv(USER_CONFIG_ENV, str(elsewhere))
    assert composed("material=their_fjf").material.fjf.poisson == pytest.approx(
        json.loads((out / "calibration.json").read_text())["optimum"]["actual"]["fjf.poisson"])


def test_cli_calibrate_rejects_bad_input_before_simulating(tmp_path):
    done = fjfsim("task=calibrate", "calibration=bayes", "+scene.name=repose", "calibration.simulator=synthetic",
                  "calibration.factors.A.high=0.7", "calibration.store=null", f"hydra.run.dir={tmp_path / 'run'}",
                  cwd=tmp_path)
    assert done.returncode == 2
    assert "factor A (fjf.poisson) high: material.fjf.poisson = 0.7 is outside the allowed range" in done.stderr
    assert not (tmp_path / "run" / "calibration.json").exists()

"""Non-physical input stops before simulating, naming the parameter and its range; blow-ups stop cleanly;
a run that cannot finish says so in results.json; a stop signal ends a run and its workers cleanly."""

import errno
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fjfsim import shapes
from fjfsim.runs.batch import local_executor
from fjfsim.errors import IncompleteResult, Interrupted, OutputError, UserError
from fjfsim.factory import JujubeSizes
from fjfsim.interrupts import stop_on_signals
from fjfsim.checks import ParameterError
from fjfsim.materials import materials_from_config, paper_calibrated_materials
from fjfsim.model import ModelBuilder
from fjfsim.runner import run_scene
from fjfsim.scenes import Scene, SceneResult
from fjfsim.shipped import shipped_config
from fjfsim.simulation import Simulation, SimulationBlowUp, time_step

TESTS = Path(__file__).resolve().parent

PAPER = shipped_config("material/paper_calibrated")


@pytest.mark.parametrize(
    "path, value, fragment",
    [
        ("fjf.poisson", 0.5, "material.fjf.poisson = 0.5 is outside the allowed range (-1, 0.5)"),
        ("fjf.poisson", -1.2, "material.fjf.poisson"),
        ("fjf.shear_modulus", 0.0, "material.fjf.shear_modulus = 0.0 is outside the allowed range (0, inf)"),
        ("steel.density", -7850.0, "material.steel.density"),
        ("fjf_fjf.restitution", 0.0, "material.fjf_fjf.restitution = 0.0 is outside the allowed range (0, 1]"),
        ("fjf_steel.restitution", 1.2, "material.fjf_steel.restitution"),
        ("fjf_fjf.static_friction", -0.1, "material.fjf_fjf.static_friction = -0.1 is outside the allowed range [0, inf)"),
        ("fjf_steel.rolling_friction", float("nan"), "material.fjf_steel.rolling_friction"),
        ("fjf.density", "heavy", "material.fjf.density = 'heavy' is not a number"),
        ("fjf.density", True, "material.fjf.density = True is not a number"),  # float(True) would be 1 kg/m^3
    ],
)
def test_non_physical_material_is_rejected_with_its_name_and_range(path, value, fragment):
    cfg = {k: dict(v) for k, v in PAPER.items()}
    name, key = path.split(".")
    cfg[name][key] = value
    with pytest.raises(ParameterError) as err:
        materials_from_config(cfg)
    assert fragment in str(err.value)


@pytest.mark.quick
def test_material_config_structure_errors():
    with pytest.raises(ParameterError, match="missing"):
        materials_from_config({"fjf": {"density": 800.0, "poisson": 0.3}})
    with pytest.raises(ParameterError, match="<solid>_<solid>"):
        materials_from_config({**PAPER, "fjf_glass": {"restitution": 0.5, "static_friction": 0.5, "rolling_friction": 0.0}})
    with pytest.raises(ParameterError, match="has keys"):
        materials_from_config({**PAPER, "fjf": {"density": 800.0, "colour": "red"}})
    with pytest.raises(ParameterError, match="material.fjf = 3 must be a mapping"):
        materials_from_config({**PAPER, "fjf": 3})
    with pytest.raises(ParameterError, match="must be a mapping of solids"):
        materials_from_config([1, 2])


@pytest.mark.parametrize(
    "pair, fragment",
    [
        ("steel_fjf", "extension.cohesion.pairs.steel_fjf: the material calls this pair 'fjf_steel'"),
        ("fjf_glass", "extension.cohesion.pairs.fjf_glass: the material has no contact pair 'fjf_glass'"),
        ("fjf_stel", "no contact pair 'fjf_stel'; its pairs: ['fjf_fjf', 'fjf_pu_belt', 'fjf_rubber', 'fjf_steel']"),
    ],
)
def test_per_pair_extension_override_must_name_a_pair_of_the_material(pair, fragment):
    """An override for a pair the material does not have would be silently unused."""
    cohesion = {"cohesion": {"energy_density": 1e4, "pairs": {pair: {"energy_density": 5e4}}}}
    with pytest.raises(ParameterError) as err:
        materials_from_config({**PAPER, "extensions": cohesion})
    assert fragment in str(err.value)
    with pytest.raises(ParameterError, match="extension.cohesion = 3 must be a mapping"):
        materials_from_config({**PAPER, "extensions": {"cohesion": 3}})
    named = {"cohesion": {"energy_density": 1e4, "pairs": {"fjf_steel": {"energy_density": 5e4}}}}
    setting = materials_from_config({**PAPER, "extensions": named}).extensions[0]
    assert setting.values_for("fjf_steel")["energy_density"] == 5e4


def test_any_pair_a_config_defines_is_used():
    cfg = {**PAPER, "rubber": {"density": 1100.0, "poisson": 0.45, "shear_modulus": 1e6},
           "fjf_rubber": {"restitution": 0.6, "static_friction": 0.9, "rolling_friction": 0.01}}
    table = materials_from_config(cfg)
    assert table.pair("rubber", "fjf").static_friction == 0.9


@pytest.mark.parametrize("fraction", [0.0, -0.1, 0.6, float("inf")])
@pytest.mark.quick
def test_unstable_time_step_fraction_is_rejected(fraction):
    b = ModelBuilder(paper_calibrated_materials())
    b.add_clump(shapes.sphere(0.01), "fjf", (0, 0, 0))
    model = b.finalize("cpu")
    with pytest.raises(ParameterError, match="timestep.rayleigh_fraction"):
        time_step(model, fraction)


def test_time_step_of_a_model_without_bodies_is_sized_by_the_particles_material_not_by_a_wall():
    """A factory's model has walls and no body before its first insertion: the step is the fruit's Rayleigh step
    (with the material named), never the steel wall's, which is a hundred times shorter."""
    import trimesh

    from fjfsim.materials import rayleigh_time_step
    from fjfsim.model import Wall

    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("plate", trimesh.creation.box(extents=(0.3, 0.3, 0.02)), "steel"))
    model = b.finalize("cpu", body_capacity=4, sphere_capacity=4)
    with pytest.raises(ValueError, match="materials="):
        time_step(model, 0.1, min_radius=0.008)
    fjf = mats.materials[mats.index("fjf")]
    assert time_step(model, 0.1, materials=["fjf"], min_radius=0.008) == pytest.approx(0.1 * rayleigh_time_step(fjf, 0.008))


def test_blown_up_simulation_stops_with_step_time_particle_and_keeps_last_valid_state():
    """A pile of spheres on a plate with a time step far beyond the stable range must stop, not write garbage."""
    import trimesh

    from fjfsim.model import Wall

    b = ModelBuilder(paper_calibrated_materials())
    plate = trimesh.creation.box(extents=(0.3, 0.3, 0.02))
    plate.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("plate", plate, "steel"))
    for k in range(8):
        b.add_clump(shapes.sphere(0.01), "fjf", (0.0005 * k, 0, 0.0098 + 0.0196 * k))
    model = b.finalize("cpu")
    sim = Simulation(model, 10 * time_step(model, 0.5), max_speed=20.0, check_interval=10)
    with pytest.raises(SimulationBlowUp) as err:
        sim.step(5000)
    msg = str(err.value)
    assert "blew up by step" in msg and "particle" in msg and "timestep.rayleigh_fraction" in msg
    assert 0 <= err.value.body < 8
    assert np.isfinite(sim.body("position")).all() and np.isfinite(sim.body("velocity")).all()
    assert np.linalg.norm(sim.body("velocity"), axis=1).max() <= 20.0
    assert sim.steps % 10 == 0 and sim.steps < err.value.step  # rolled back to the last checked state


# -- run settings: refused before anything is simulated or written -----------------------------------


@pytest.mark.parametrize(
    "setting, value, fragment",
    [
        ("seed", 1.5, "seed = 1.5 must be a whole number >= 0"),  # int() would run seed 1
        ("seed", True, "seed = True must be a whole number"),
        ("seed", "x", "seed = 'x' must be a whole number"),
        ("seed", None, "seed = None must be a whole number"),
        ("seed", -1, "seed = -1 must be a whole number >= 0"),
        ("seed", 2**64, "seed = 18446744073709551616 is outside the allowed range [0, 2^63 - 1]"),
        ("device", "banana", "device = 'banana' is not available here; devices: ['cpu'"),
        ("device", "cuda:99", "device = 'cuda:99' is not available here"),
        ("solver", {"skin_fraction": 0}, "solver.skin_fraction = 0 is outside the allowed range (0, inf)"),
        ("solver", {"skin_fraction": -0.25}, "solver.skin_fraction = -0.25 is outside"),
        ("solver", {"max_speed_m_s": 0}, "solver.max_speed_m_s = 0 is outside"),
        ("solver", {"damping_rate_limit": 0}, "solver.damping_rate_limit = 0 is outside the allowed range (0, inf)"),
        ("solver", {"damping_rate_limit": "high"}, "solver.damping_rate_limit = 'high' is not a number"),
        ("solver", {"parallel_contact_damping": "yes"}, "solver.parallel_contact_damping = 'yes' must be true or false"),
        ("solver", {"skin": 0.01}, "solver.skin is not a solver setting; settings: ["),
        ("rerun", "maybe", "output.rerun = 'maybe' must be true or false"),  # bool("maybe") is True
        ("final_state", 1, "output.final_state = 1 must be true or false"),
        ("log_interval_s", 0, "output.log_interval_s = 0 is outside the allowed range (0, inf)"),
        ("log_interval_s", -0.05, "output.log_interval_s = -0.05 is outside"),
        ("progress_interval_s", -1, "output.progress_interval_s = -1 is outside the allowed range [0, inf)"),
    ],
)
def test_bad_run_setting_is_refused_naming_it_before_anything_is_written(tmp_path, setting, value, fragment):
    with pytest.raises(UserError) as err:
        run_scene("impact", {}, PAPER, tmp_path / "run", **{setting: value})
    assert fragment in str(err.value)
    assert not (tmp_path / "run").exists()


def test_truncation_at_zero_sds_is_refused_with_what_to_do_instead():
    """truncate_sd = 0 hung in the rejection sampler; it reads as "no truncation" to some users and
    "no spread" to the sampler, so it is refused, pointing at SD 0 for fixed sizes."""
    with pytest.raises(ParameterError, match=r"sizes.truncate_sd = 0 .* set length_sd_m and width_sd_m to 0"):
        JujubeSizes(0.030, 0.002, 0.022, 0.0015, truncate_sd=0.0)
    with pytest.raises(ParameterError, match=r"sizes.truncate_sd = -1.0 is outside the allowed range \(0, 5\]"):
        JujubeSizes(0.030, 0.002, 0.022, 0.0015, truncate_sd=-1.0)


@pytest.mark.parametrize("t", [0.05, 1.0, 3.0])
def test_truncated_normal_sizes_have_the_closed_form_spread(t):
    """A normal truncated at +-t SDs has variance sd^2 (1 - 2 t phi(t) / (2 Phi(t) - 1)); every draw lies within
    the bounds. 200 000 draws: the variance's relative SE is ~0.3 %, the tolerance 1.5 %."""
    from scipy.stats import norm

    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015, truncate_sd=t)
    L, W = sizes.sample(np.random.default_rng(11), 200_000)
    z = np.concatenate([(L - 0.030) / 0.002, (W - 0.022) / 0.0015])  # length >= width swaps no pair here
    expected = 1 - 2 * t * norm.pdf(t) / (2 * norm.cdf(t) - 1)
    assert np.abs(z).max() <= t * (1 + 1e-9)
    assert np.var(z) == pytest.approx(expected, rel=0.015)
    assert abs(np.mean(z)) < 4 * np.sqrt(expected / z.size)


@pytest.mark.parametrize("mesh", ["missing.stl", "notes.stl", "folder", 42])
def test_a_bad_fruit_mesh_file_is_refused_naming_the_setting(tmp_path, mesh):
    (tmp_path / "notes.stl").write_text("not a mesh\n")
    (tmp_path / "folder").mkdir()
    path = mesh if isinstance(mesh, int) else str(tmp_path / mesh)
    with pytest.raises(ParameterError, match=r"sizes.mesh_file = "):
        JujubeSizes(0.030, 0.002, 0.022, 0.0015, mesh_file=path)


def test_a_result_store_damaged_after_its_header_is_refused_when_opened(tmp_path):
    """Damage past the first page only shows when those pages are read: after the first simulations."""
    from fjfsim.runs.store import ResultStore, simulation_spec

    path = tmp_path / "store.sqlite"
    store = ResultStore(path)
    for i in range(30):  # ~25 pages of 4 kB
        store.put(simulation_spec("impact", {"i": i}, {}, seed=i, rayleigh_fraction=0.1), "ok",
                  results={"x": i, "padding": "y" * 3000})
    import sqlite3

    with sqlite3.connect(path) as db:
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    with open(path, "r+b") as f:
        f.seek(4 * 4096)
        f.write(np.random.default_rng(0).bytes(4 * 4096))
    with pytest.raises(ValueError, match="cannot be opened as SQLite: database disk image is malformed"):
        ResultStore(path)


def test_a_result_store_holding_a_row_its_schema_forbids_is_refused_when_opened(tmp_path):
    """quick_check also reports rows that break the schema's constraints, without raising itself."""
    import sqlite3

    from fjfsim.runs.store import ResultStore

    ResultStore(tmp_path / "store.sqlite")
    with sqlite3.connect(tmp_path / "store.sqlite") as db:
        db.execute("PRAGMA ignore_check_constraints = 1")
        db.execute("INSERT INTO simulations VALUES ('k', 'impact', 0, '{}', 'maybe', NULL, NULL, 1, 't', 't')")
    with pytest.raises(ValueError, match="damaged: CHECK constraint failed in simulations"):
        ResultStore(tmp_path / "store.sqlite")


# -- what a run writes when it does not end well -------------------------------------------------------


class ProbeScene(Scene):
    """One falling sphere; reads results.json while it runs, then finishes, is interrupted or crashes
    (``params["then"]``)."""

    name = "probe"

    @classmethod
    def defaults(cls) -> dict:
        return {"then": "finish"}  # a scene without a config file

    def run(self):
        ctx = self.context
        seen = json.loads((ctx.output_dir / "results.json").read_text())
        b = ModelBuilder(ctx.materials)
        b.add_clump(shapes.sphere(0.01), "fjf", (0.0, 0.0, 0.1))
        sim = ctx.make_simulation(b)
        sim.step(10)
        if self.params["then"] == "interrupt":
            raise Interrupted(signal.SIGTERM)
        if self.params["then"] == "crash":
            raise RuntimeError("a bug in the scene")
        if self.params["then"] == "record":
            ctx.record(sim, force=True)
        return SceneResult({"height_m": float(sim.body("position")[0, 2]), "seen_while_running": seen}, sim)


@pytest.fixture
def probe_scene(monkeypatch):
    monkeypatch.setattr("fjfsim.runner.load_scene", lambda name: ProbeScene)


def _results(folder: Path) -> dict:
    return json.loads((folder / "results.json").read_text())


@pytest.mark.quick
def test_results_json_is_written_at_start_incomplete_with_the_config_and_last_with_the_measurement(tmp_path, probe_scene):
    results = run_scene("probe", {"then": "finish"}, PAPER, tmp_path, rerun=False, resolved_config={"seed": 0})
    seen = results["seen_while_running"]
    assert seen["complete"] is False and "not finished" in seen["error"] and seen["config"] == {"seed": 0}
    final = _results(tmp_path)
    assert final["complete"] is True and final["error"] is None and 0.09 < final["height_m"] < 0.1
    assert (tmp_path / "final_state.npz").is_file() and not list(tmp_path.glob("*.partial.npz"))


@pytest.mark.parametrize("then, raised, error", [("interrupt", Interrupted, "interrupted by SIGTERM"),
                                                 ("crash", RuntimeError, "RuntimeError: a bug in the scene")])
def test_a_run_stopped_on_the_way_says_so_and_reraises(tmp_path, probe_scene, then, raised, error):
    with pytest.raises(raised):
        run_scene("probe", {"then": then}, PAPER, tmp_path)
    results = _results(tmp_path)
    assert results["complete"] is False and results["error"] == error and results["steps"] == 10
    assert "height_m" not in results and (tmp_path / "final_state.npz").is_file()
    verify = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(tmp_path / "run.rrd")],
                            capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr


def test_a_final_state_that_cannot_be_written_keeps_the_measurement(tmp_path, probe_scene, monkeypatch):
    def full_disk(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("fjfsim.runner.write_final_state_of", full_disk)
    with pytest.raises(OutputError, match="final_state.npz: No space left on device") as err:
        run_scene("probe", {"then": "finish"}, PAPER, tmp_path, rerun=False)
    results = _results(tmp_path)
    assert results["complete"] is True and "height_m" in results and "No space" in results["final_state_error"]
    assert err.value.results["height_m"] == results["height_m"]
    assert not list(tmp_path.glob("final_state*"))


def test_a_recording_that_cannot_be_started_stops_before_simulating(tmp_path, probe_scene, monkeypatch):
    def full_disk(*args, **kwargs):
        raise RuntimeError("Failed to encode LogMsg: Failed to write: No space left on device (os error 28)")

    monkeypatch.setattr("fjfsim.io.recording.make_recorder", full_disk)  # what Rerun raises on a full disk
    monkeypatch.setattr(ProbeScene, "run", lambda self: pytest.fail("simulated although nothing could be recorded"))
    with pytest.raises(OutputError, match="run.rrd: Failed to encode LogMsg"):
        run_scene("probe", {"then": "finish"}, PAPER, tmp_path)
    assert _results(tmp_path)["complete"] is False


def test_a_disk_that_fills_up_while_the_outputs_are_written_keeps_the_measurement(tmp_path, probe_scene, monkeypatch):
    """results.json takes the measurement before the larger final_state.npz fills the disk."""
    write_text, disk = Path.write_text, {"full": False}

    def final_state_fills_the_disk(*args, **kwargs):
        disk["full"] = True
        raise OSError(errno.ENOSPC, "No space left on device")

    def write_while_space(path, *args, **kwargs):
        if disk["full"]:
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_text(path, *args, **kwargs)

    monkeypatch.setattr("fjfsim.runner.write_final_state_of", final_state_fills_the_disk)
    monkeypatch.setattr(Path, "write_text", write_while_space)
    with pytest.raises(OutputError, match="final_state.npz: No space left on device"):
        run_scene("probe", {"then": "finish"}, PAPER, tmp_path, rerun=False)
    results = _results(tmp_path)
    assert results["complete"] is True and 0.09 < results["height_m"] < 0.1


def test_a_full_disk_at_the_start_stops_before_simulating(tmp_path, probe_scene, monkeypatch):
    write_text = Path.write_text

    def full_for_results(path, *args, **kwargs):
        if path.name.startswith("results.json"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_text(path, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_for_results)
    monkeypatch.setattr(ProbeScene, "run", lambda self: pytest.fail("simulated although nothing could be recorded"))
    with pytest.raises(OutputError, match="results.json: No space left on device"):
        run_scene("probe", {"then": "finish"}, PAPER, tmp_path, rerun=False)
    assert not list(tmp_path.iterdir())


# -- stop signals -------------------------------------------------------------------------------------


@pytest.mark.quick
def test_a_stop_signal_raises_interrupted_once_and_the_old_handlers_come_back():
    """The first signal stops the run; one arriving while it writes its results must not cut that short."""
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted) as err:
        with stop_on_signals():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)
            finally:  # the clean-up: a second signal is ignored
                os.kill(os.getpid(), signal.SIGHUP)
                time.sleep(0.05)
    assert err.value.signum == signal.SIGTERM and err.value.exit_status == 143 and str(err.value) == "interrupted by SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.quick
def test_a_second_signal_while_the_block_restores_its_handlers_does_not_replace_the_first(monkeypatch):
    """The race behind SIGTERM-then-SIGINT exiting 130 under load: a SIGINT handled while the block's end puts the
    old handlers back (here: sent from inside that restore) found the state already cleared and raised a second
    Interrupted over the first. The command's block keeps the stop signals ignored afterwards."""
    from fjfsim import interrupts

    real_signal, sent = signal.signal, []

    def restore(signum, handler):
        if not sent:  # the first handler put back: a SIGINT lands now
            sent.append(signum)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)  # Python runs the pending handler here
        return real_signal(signum, handler)

    before = {s: signal.getsignal(s) for s in interrupts.STOP_SIGNALS}
    try:
        with pytest.raises(Interrupted) as err:
            with stop_on_signals(ignore_after_stop=True):
                try:
                    os.kill(os.getpid(), signal.SIGTERM)
                    time.sleep(5)
                finally:  # the run's clean-up is done; the block's end comes next
                    monkeypatch.setattr(signal, "signal", restore)
    finally:
        monkeypatch.setattr(signal, "signal", real_signal)
        for s, handler in before.items():
            real_signal(s, handler)
    assert err.value.signum == signal.SIGTERM and err.value.exit_status == 143


def _wait_for(paths, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while not all(Path(p).exists() for p in paths):
        assert time.monotonic() < deadline, f"not all of {paths} appeared"
        time.sleep(0.05)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_pools_workers_stop_with_an_interrupted_parent_and_queued_work_never_starts(tmp_path, monkeypatch):
    """A SIGTERM to the driver reaches its two running workers, which record the interruption and exit;
    the two queued runs never start (one already sits in the pool's call queue), and the driver does
    not wait for them."""
    monkeypatch.syspath_prepend(str(TESTS))
    from stand_in_work import wait_then_mark

    markers = [str(tmp_path / f"run{i}") for i in range(4)]
    pool = local_executor(2)  # the pool of a calibration's or a diagnosis' simulations
    t0 = time.monotonic()
    with pytest.raises(Interrupted):
        with stop_on_signals(), pool:
            for m in markers:
                pool.submit(wait_then_mark, m, 120.0, 1.0)  # 1 s to "write the results", as run_scene does
            _wait_for([m + ".started" for m in markers[:2]])
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(120)
    assert time.monotonic() - t0 < 60
    pids = [int(Path(m + ".started").read_text()) for m in markers[:2]]
    assert [Path(m).read_text() for m in markers[:2]] == ["interrupted by SIGTERM"] * 2
    assert not any(Path(m + ".started").exists() for m in markers[2:])
    deadline = time.monotonic() + 10
    while not all(map(_gone, pids)):
        assert time.monotonic() < deadline, "a worker outlived the pool"
        time.sleep(0.05)


def test_a_worker_whose_parent_is_killed_stops_its_run(tmp_path):
    """SIGKILL leaves the driver no chance to pass anything on: the workers notice it is gone."""
    marker = str(tmp_path / "run")
    driver = (f"import sys, time; sys.path.insert(0, {str(TESTS)!r})\n"
              "from fjfsim.runs.batch import local_executor\nfrom stand_in_work import wait_then_mark\n"
              "if __name__ == '__main__':\n"
              f"    pool = local_executor(2); pool.submit(wait_then_mark, {marker!r}, 120.0); time.sleep(120)\n")
    (tmp_path / "driver.py").write_text(driver)
    proc = subprocess.Popen([sys.executable, str(tmp_path / "driver.py")])
    try:
        _wait_for([marker + ".started"])
    finally:
        proc.kill()
        proc.wait()
    _wait_for([marker], timeout_s=20)
    assert Path(marker).read_text() == "interrupted by SIGTERM"


# -- the user config folder: materials, read as data -----------------------------------------------------

RUNS_CODE = "# @package _global_\nhydra:\n  callbacks:\n    run_code:\n      _target_: builtins.print\n"


def _material_yaml(**fjf) -> str:
    import yaml

    return yaml.safe_dump({**PAPER, "fjf": {**PAPER["fjf"], **fjf}})


@pytest.mark.parametrize(
    "text, fragment",
    [
        (RUNS_CODE, "material.hydra has keys ['callbacks']"),  # Hydra would instantiate builtins.print
        ("defaults:\n  - /task: calibrate\n", "material.defaults = [{'/task': 'calibrate'}] must be a mapping"),
        (_material_yaml(density="${oc.env:HOME}"), "material.fjf.density = '${oc.env:HOME}' is not a number"),
        (_material_yaml(name="${oc.env:HOME}"), "material.fjf.name = '${oc.env:HOME}' is not a number"),
        ("fjf: &solid {density: 1.0, poisson: 0.3, shear_modulus: 1.0}\nsteel: *solid\n", "anchors or aliases"),
    ],
)
def test_a_file_in_the_user_config_folder_is_read_as_a_material_and_nothing_else(tmp_path, monkeypatch, text, fragment):
    from fjfsim.config_search import compose

    (tmp_path / "user" / "material").mkdir(parents=True)
    (tmp_path / "user" / "material" / "bad.yaml").write_text(text)
    monkeypatch.setenv("FJFSIM_CONFIG_DIR", str(tmp_path / "user"))
    with pytest.raises(Exception) as err:
        compose(["material=bad"])
    assert fragment in str(err.value)


def test_a_material_file_too_large_to_be_a_material_is_refused_unread(tmp_path, monkeypatch):
    from fjfsim.config_search import compose

    (tmp_path / "user" / "material").mkdir(parents=True)
    (tmp_path / "user" / "material" / "huge.yaml").write_text("# " + "x" * 1_000_000 + "\n" + _material_yaml())
    monkeypatch.setenv("FJFSIM_CONFIG_DIR", str(tmp_path / "user"))
    with pytest.raises(Exception, match="is larger than 1000000 bytes"):
        compose(["material=huge"])


def test_the_user_config_folder_offers_its_materials_and_no_other_group(tmp_path, monkeypatch):
    from fjfsim.config_search import compose

    (tmp_path / "user" / "material").mkdir(parents=True)
    (tmp_path / "user" / "scene").mkdir()
    (tmp_path / "user" / "material" / "mine.yaml").write_text("# calibrated\n" + _material_yaml(poisson=0.3))
    (tmp_path / "user" / "scene" / "mine.yaml").write_text("name: impact\n")
    monkeypatch.setenv("FJFSIM_CONFIG_DIR", str(tmp_path / "user"))
    material = compose(["material=mine"]).material
    assert material.fjf.poisson == 0.3 and material.fjf.shear_modulus == PAPER["fjf"]["shear_modulus"]
    with pytest.raises(Exception, match="Could not find 'scene/mine'"):
        compose(["+scene=mine"])


# -- task settings -------------------------------------------------------------------------------------


def _run_task(out: Path, *overrides):
    """A task run in this process as the fjfsim command runs it (its Hydra config set, output into ``out``)."""
    from hydra import compose, initialize_config_module
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    from fjfsim.config_search import register_search_path
    from fjfsim.tasks import run_task

    register_search_path()
    with initialize_config_module(config_module="fjfsim.configs", version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides), return_hydra_config=True)
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(out)
    HydraConfig.instance().set_config(cfg)
    return run_task(cfg)


SYNTHETIC_CALIBRATION = ("task=calibrate", "+scene=repose", "calibration.simulator=synthetic", "calibration.store=null",
                         "calibration.material_dir=null")


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("calibration.material_name=../../escaped", "calibration.material_name = '../../escaped' must be a plain name"),
        ("calibration.retry_failed=maybe", "calibration.retry_failed = 'maybe' must be true or false"),
        ("calibration.n_jobs=1.5", "calibration.n_jobs = 1.5 must be a whole number >= 1"),
        ("seed=1.5", "seed = 1.5 must be a whole number >= 0"),  # every task: int(cfg.seed) would calibrate seed 1
    ],
)
def test_a_bad_calibration_setting_is_refused_before_any_simulation(tmp_path, override, fragment):
    with pytest.raises(UserError) as err:
        _run_task(tmp_path / "out", *SYNTHETIC_CALIBRATION, override)
    assert fragment in str(err.value)
    assert not (tmp_path / "out").exists() and not list(tmp_path.rglob("escaped*"))


def repose_target(folder, mean: float, observable: str = "angle_of_repose_deg"):
    """A measured-data file holding one repose measurement (the calibration's target)."""
    path = folder / "target.yaml"
    path.write_text(f"provenance: a test\nmeasurements:\n  - scene: repose\n    conditions: {{}}\n"
                    f"    observable: {observable}\n    mean: {mean}\n    sd: 1.0\n    n: 3\n")
    return path


def test_a_target_the_scene_does_not_measure_is_refused_before_any_simulation(tmp_path):
    data = repose_target(tmp_path, 29.85, observable="angle_of_repose")
    with pytest.raises(UserError, match="angle_of_repose.*angle_of_repose_deg"):
        _run_task(tmp_path / "out", *SYNTHETIC_CALIBRATION, f"calibration.data={data}")
    assert not (tmp_path / "out").exists()


def test_a_material_folder_that_cannot_be_written_is_refused_before_the_calibration(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(UserError, match="calibration.material_dir: the folder .* cannot be written"):
        _run_task(tmp_path / "out", *SYNTHETIC_CALIBRATION[:-1], f"calibration.material_dir={blocker / 'material'}")


@pytest.mark.quick
def test_a_calibration_that_stops_on_the_way_writes_what_it_has_and_is_incomplete(tmp_path):
    """An angle of repose of 80 deg is beyond what the factor region gives: the paper workflow stops."""
    from fjfsim.errors import IncompleteResult

    with pytest.raises(IncompleteResult, match="calibration stopped: .*partial results: "):
        _run_task(tmp_path / "out", *SYNTHETIC_CALIBRATION, f"calibration.data={repose_target(tmp_path, 80.0)}",
                  "calibration.tolerance=1.3")  # 5 seeds at the synthetic 0.8 deg verify no less than 1.22
    assert "error" in json.loads((tmp_path / "out" / "calibration.json").read_text())


def _job(sweep: Path, number: int, overrides: str, **files) -> Path:
    job = sweep / str(number)
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text(overrides)
    for name, content in files.items():
        (job / f"{name}.json").write_text(json.dumps(content))
    return job


@pytest.mark.quick
def test_collect_gives_every_job_a_status_and_refuses_a_value_the_runs_did_not_measure(tmp_path, capsys):
    import csv

    from fjfsim.errors import IncompleteResult

    sweep = tmp_path / "sweep"
    _job(sweep, 0, "- seed=0\n", results={"scene": "impact", "complete": True, "restitution_measured": 0.3})
    _job(sweep, 1, "- seed=1\n", results={"scene": "impact", "complete": False, "error": "interrupted by SIGTERM"})
    _job(sweep, 2, "- seed=x\n", error={"exit_status": 2, "error": "seed = 'x' must be a whole number >= 0"})
    _job(sweep, 3, "- seed=3\n")  # killed before its run began
    _run_task(tmp_path / "c", "task=collect", f"task.dir={sweep}")
    with open(tmp_path / "c" / "results.csv") as f:
        assert [(r["seed"], r["status"]) for r in csv.DictReader(f)] == [
            ("0", "complete"), ("1", "incomplete"), ("x", "failed"), ("3", "missing")]
    listed = capsys.readouterr().err
    assert "incomplete: " in listed and "interrupted by SIGTERM" in listed and "status 2: seed = 'x'" in listed
    with pytest.raises(UserError, match=r"task.value = 'restitution' is not a number the runs measured; "
                                        r"numbers: \['restitution_measured'\]"):
        _run_task(tmp_path / "c", "task=collect", f"task.dir={sweep}", "task.value=restitution")
    with pytest.raises(UserError, match="task.dir is not set"):
        _run_task(tmp_path / "c", "task=collect")
    for job in ("0", "1"):
        (sweep / job / "results.json").unlink()
    with pytest.raises(IncompleteResult, match="no job under .* is complete"):
        _run_task(tmp_path / "c", "task=collect", f"task.dir={sweep}")


# -- round three (issue 23): nothing overwritten, nothing lost, no run without an end ----------------------

SYNTHETIC_BAYES = ("task=calibrate", "calibration=bayes", "+scene=repose", "calibration.simulator=synthetic",
                   "calibration.store=null", "calibration.n_jobs=1", "calibration.run_anyway=true")
"""A synthetic Bayesian calibration run even where the pre-flight shows its tolerance unverifiable (these tests
are about its files, not its verdict)."""


@pytest.mark.parametrize("budget, verified", [("calibration.settings.max_simulations=6", False),
                                              ("calibration.settings.max_simulations=20", True)])
def test_a_calibration_never_replaces_a_material_file_and_shares_only_a_verified_one(tmp_path, budget, verified):
    """A material of the same name already in the material folder (and in a reused run folder) is kept; a
    verified calibration writes the next free name, an unverified one (its budget spent) none there."""
    shared, out = tmp_path / "material", tmp_path / "out"
    shared.mkdir()
    out.mkdir()
    for folder in (shared, out):
        (folder / "mine.yaml").write_text("# the user's own\n")
    quick = ("calibration.confidence=0", "calibration.verification_seeds=5") if verified else ()
    args = (*SYNTHETIC_BAYES, budget, *quick, "calibration.material_name=mine", f"calibration.material_dir={shared}")
    if verified:
        result = _run_task(out, *args)
    else:  # stopped without a verified point: exit 3 (IncompleteResult), its report written first
        with pytest.raises(IncompleteResult, match="WITHOUT a verified point"):
            _run_task(out, *args)
        result = json.loads((out / "calibration.json").read_text())
    assert bool((result["verification"] or {}).get("met")) is verified
    for folder in (shared, out):
        assert (folder / "mine.yaml").read_text() == "# the user's own\n"
    assert (out / "mine_2.yaml").is_file()
    assert (shared / "mine_2.yaml").is_file() is verified
    assert sorted(p.name for p in shared.iterdir()) == ["mine.yaml"] + ["mine_2.yaml"] * verified


def test_a_calibration_re_summarised_from_its_store_keeps_its_identical_material_file(tmp_path):
    """The same material and header again (a calibration re-run from a full store) keep the file; any difference
    (here the verification) still goes to the next free name."""
    from fjfsim.calibration.report import write_material

    result = {"strategy": "paper", "verification": {"met": True, "statement": "met", "time_step_s": 1.6e-4},
              "optimum": {"actual": {"fjf_fjf.static_friction": 0.9}}, "rayleigh_fraction": 0.22,
              "target": {"observable": "angle_of_repose", "value": 29.85}, "simulations": {"used": 34},
              "material": {"fjf_fjf": {"static_friction": 0.9}}}
    first = write_material(result, tmp_path / "material.yaml")
    assert write_material(result, tmp_path / "material.yaml") == first == tmp_path / "material.yaml"
    changed = result | {"verification": result["verification"] | {"statement": "met again"}}
    assert write_material(changed, tmp_path / "material.yaml") == tmp_path / "material_2.yaml"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["material.yaml", "material_2.yaml"]


TINY_HEAP = ("+scene=repose", "scene.n_particles=50", "scene.cylinder_inner_diameter_m=0.1",
             "scene.cylinder_height_m=0.3", "output.progress_interval_s=0")
# A tiny heap that settles 20 s before and after its lift, so that a signal lands while it simulates: the settle
# ends at scene.max_*_settle_s whatever scene.min_settle_s asks (3 s and 8 s by default), so both are raised with it.
SLOW_SETTLE = ("scene.min_settle_s=20.0", "scene.max_fill_settle_s=20.0", "scene.max_final_settle_s=20.0")


def _fjfsim_process(*args, cwd) -> subprocess.Popen:
    """The ``fjfsim`` command in a process group of its own (signals sent as a terminal sends Ctrl-C)."""
    return subprocess.Popen([sys.executable, "-m", "fjfsim.cli", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def test_ctrl_c_on_a_local_multirun_leaves_every_running_job_whole(tmp_path):
    """Ctrl-C (SIGINT to the process group) while two jobs simulate: each writes results.json (complete: false),
    final_state.npz and a run.rrd that `rerun rrd verify` accepts (the driver used to raise, and joblib then
    killed its workers with SIGKILL while they wrote); the queued jobs do not begin; the command exits 130."""
    sweep = tmp_path / "S"
    # each job settles 20 s before and after its lift (with min_settle_s alone the settle stopped at the 3 s and
    # 8 s maxima, and a job could end before the signal), so the signal lands while both simulate
    proc = _fjfsim_process("-m", *TINY_HEAP, *SLOW_SETTLE, "seed=0,1,2,3", f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    try:
        deadline = time.monotonic() + 240
        while not ((sweep / "0" / "run.rrd").exists() and (sweep / "1" / "run.rrd").exists()):
            assert proc.poll() is None and time.monotonic() < deadline, "the jobs did not start"
            time.sleep(0.1)
        time.sleep(3.0)  # both simulating
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    from test_recording import _verify

    for job in ("0", "1"):
        results = _results(sweep / job)
        assert results["complete"] is False and results["error"] == "interrupted by SIGINT", results["error"]
        assert (sweep / job / "final_state.npz").is_file()
        assert _verify(sweep / job / "run.rrd").returncode == 0
        assert json.loads((sweep / job / "error.json").read_text())["exit_status"] == 130
    for job in ("2", "3"):
        assert not (sweep / job / "results.json").exists()
    assert "not begun" in err


def test_a_second_signal_does_not_change_the_exit_status_of_the_first(tmp_path):
    """SIGTERM, then SIGINT again and again until the command ends (one lands while it exits): 143, as error.json."""
    proc = _fjfsim_process(*TINY_HEAP, *SLOW_SETTLE, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    try:
        deadline = time.monotonic() + 240
        while not (tmp_path / "run" / "results.json").exists():
            assert proc.poll() is None and time.monotonic() < deadline, "the run did not start"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGTERM)
        # Two signals pending at once are delivered in the order of their numbers (SIGINT before SIGTERM), whatever
        # order they were sent in: the SIGTERM is given time to arrive (under load the run may not hold a core when
        # it is sent), then SIGINTs follow until the command ends.
        time.sleep(0.5)
        while proc.poll() is None and time.monotonic() < deadline:
            os.kill(proc.pid, signal.SIGINT)
            time.sleep(0.02)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 143
    assert json.loads((tmp_path / "run" / "error.json").read_text())["exit_status"] == 143


@pytest.mark.parametrize("shear_modulus, speed", [(0.465, None), (4.65, None), (10.0, 5.0)])
def test_a_sphere_that_would_tunnel_through_the_wall_is_refused_before_it_runs(tmp_path, shear_modulus, speed):
    """Too soft for its speed: the Hertz overlap at the impact speed is many radii, so the sphere would pass the
    plate (it used to end complete, e = 0, 'stuck', with an 'overlap' of metres). Refused before simulating,
    naming the overlap and the settings that move it; nothing but error.json's would be written. (A run the
    pre-flight cannot judge is stopped in the run by the travel check: the test below.)"""
    material = {**PAPER, "fjf": {**PAPER["fjf"], "shear_modulus": shear_modulus}}
    with pytest.raises(UserError, match=r"Hertz overlap at the scene's largest approach speed .* radius"):
        run_scene("impact", {} if speed is None else {"impact_speed_m_s": speed}, material, tmp_path / "run",
                  rerun=False, final_state=False)
    assert not (tmp_path / "run" / "results.json").exists()


def test_a_step_longer_than_a_contact_can_be_seen_in_stops_the_run_before_the_sphere_passes_the_wall():
    """A sphere 0.5 mm above a 2 mm plate, moving 2 radii per step towards it: a step can carry it through unseen;
    the travel check stops the run at the first step, the sphere restored above the plate."""
    import trimesh

    from fjfsim.model import Wall

    b = ModelBuilder(paper_calibrated_materials())
    plate = trimesh.creation.box(extents=(0.3, 0.3, 0.002))
    plate.apply_translation((0, 0, -0.001))
    b.add_wall(Wall.from_trimesh("plate", plate, "steel"))
    b.add_clump(shapes.sphere(0.01), "fjf", (0, 0, 0.0105), velocity=(0, 0, -1.0))
    model = b.finalize("cpu")
    sim = Simulation(model, 0.02, gravity=(0, 0, 0), check_interval=1)  # 1 m/s x 0.02 s = 2 radii
    with pytest.raises(SimulationBlowUp, match=r"a travel of [\d.]+ sphere radii in one step") as err:
        sim.step(3)
    assert err.value.step == 1 and sim.body("position")[0, 2] == pytest.approx(0.0105)


def test_an_ordinary_impact_is_not_taken_for_tunnelling(tmp_path):
    results = run_scene("impact", {"impact_speed_m_s": 5.0}, PAPER, tmp_path, rerun=False, final_state=False)
    assert results["complete"] is True and 0 < results["max_overlap_m"] < 0.5 * 0.01


def test_a_recording_that_fails_during_the_run_keeps_the_measurement_and_exits_4(tmp_path, probe_scene, monkeypatch):
    """Rerun's writer thread dies on a full disk ("File-writer thread shut down prematurely", raised by a flush):
    the run goes on to its measurement; results.json has it and the recording's error; OutputError, not a bug."""
    from fjfsim.io.recording import NullRecorder

    class DiskFills(NullRecorder):
        def log_particles(self, *args):
            raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr("fjfsim.io.recording.make_recorder", lambda *a, **k: DiskFills())
    with pytest.raises(OutputError, match="File-writer thread shut down prematurely"):
        run_scene("probe", {"then": "record"}, PAPER, tmp_path)
    results = _results(tmp_path)
    assert results["complete"] is True and 0.09 < results["height_m"] < 0.1
    assert "File-writer thread" in results["recording_error"] and (tmp_path / "final_state.npz").is_file()
    assert not (tmp_path / ".fjfsim-reserve").exists()


def _full_disk_after(calls: int, function):
    """``function`` that raises ENOSPC from its ``calls``-th call on (a disk that fills during the run)."""
    count = {"n": 0}

    def wrapped(*args, **kwargs):
        count["n"] += 1
        if count["n"] >= calls:
            raise OSError(errno.ENOSPC, "No space left on device")
        return function(*args, **kwargs)
    return wrapped


def test_a_vtk_series_that_fills_the_disk_ends_there_and_the_run_keeps_its_measurement_exit_4(tmp_path, monkeypatch):
    """The disk fills after the first VTK frame: the run goes on to its measurement, results.json keeps it with
    vtk_error, and the run ends as an OutputError (exit 4) -- not a traceback (exit 1) from inside the step."""
    import fjfsim.io.export as export

    monkeypatch.setattr(export, "write_vtk_frame", _full_disk_after(2, export.write_vtk_frame))
    with pytest.raises(OutputError, match="No space left on device") as err:
        run_scene("impact", {}, PAPER, tmp_path, rerun=False, vtk_interval_s=1e-4)
    results = json.loads((tmp_path / "results.json").read_text())
    assert err.value.exit_status == 4 and results["complete"] and "restitution_measured" in results
    assert "at t = " in results["vtk_error"] and (tmp_path / "final_state.npz").is_file()


def test_a_checkpoint_that_fills_the_disk_ends_the_checkpoints_and_the_heap_keeps_its_measurement(tmp_path,
                                                                                                monkeypatch):
    """The disk fills at the first checkpoint: no torn file, no more checkpoints tried, the heap measured and kept
    in results.json with checkpoint_error, exit 4."""
    import fjfsim.io.checkpoint as checkpoint

    monkeypatch.setattr(checkpoint.np, "savez_compressed", _full_disk_after(1, checkpoint.np.savez_compressed))
    heap = {"n_particles": 12, "cylinder_inner_diameter_m": 0.09, "cylinder_height_m": 0.2,
            "fill_region_height_m": 0.08, "generation_rate_per_s": 3000.0, "lift_speed_m_s": 0.2,
            "min_settle_s": 0.05, "max_fill_settle_s": 0.3, "max_final_settle_s": 0.3, "views": 2,
            "allow_unmeasurable": True}
    with pytest.raises(OutputError, match="cannot write checkpoint") as err:
        run_scene("repose", heap, PAPER, tmp_path, rerun=False, checkpoint_interval_s=0.05)
    results = json.loads((tmp_path / "results.json").read_text())
    assert err.value.exit_status == 4 and results["complete"] and "angle_of_repose_deg" in results
    assert "No space left on device" in results["checkpoint_error"]
    assert not list((tmp_path / "checkpoints").glob("*.npz"))


def test_a_result_store_that_fills_the_disk_says_so_and_the_calibration_keeps_its_results(tmp_path, monkeypatch):
    """SQLite rolls a transaction back itself when the disk is full: the store's own error is shown (it was hidden
    behind 'cannot rollback - no transaction is active'), and a calibration writes its report, then exits 4."""
    import sqlite3
    from contextlib import contextmanager

    from fjfsim.runs.store import ResultStore, simulation_spec

    path = tmp_path / "store.sqlite"
    store = ResultStore(path)
    connect = ResultStore._connect

    @contextmanager
    def full_disk(self):
        with connect(self) as db:
            pages = db.execute("PRAGMA page_count").fetchone()[0]
            db.execute(f"PRAGMA max_page_count = {pages}")
            yield db

    monkeypatch.setattr(ResultStore, "_connect", full_disk)
    with pytest.raises(OutputError, match=f"result store {path} cannot be written: database or disk is full"):
        store.put(simulation_spec("impact", {"i": 0}, {}, seed=0, rayleigh_fraction=0.1), "ok",
                  results={"padding": "y" * 20000})
    out = tmp_path / "out"
    with pytest.raises(OutputError, match="database or disk is full; the calibration's results are in"):
        _run_task(out, *(a for a in SYNTHETIC_BAYES if not a.startswith("calibration.store=")), f"calibration.store={path}",
                  "calibration.settings.max_simulations=6", "calibration.material_dir=null")
    assert json.loads((out / "calibration.json").read_text())["simulations"]["used"] >= 5


@pytest.mark.parametrize("setting, fragment", [
    ({"rayleigh_fraction": 1e-9}, "run.max_steps = 10000000: this run would take ~"),
    ({"max_steps": 1000}, "run.max_steps = 1000: this run would take ~"),
])
def test_a_run_estimated_beyond_run_max_steps_is_refused_before_its_first_step_leaving_nothing(tmp_path, setting,
                                                                                              fragment):
    """The scene's longest simulated time / dt, against run.max_steps, before the first step; the refusal gives
    the estimate and leaves no results.json, run.rrd or final_state.npz (error.json is the command's)."""
    with pytest.raises(UserError, match=fragment) as err:
        run_scene("roll", {}, PAPER, tmp_path / "run", **setting)
    assert "steps (3 s simulated at dt = " in str(err.value)
    assert not [p.name for p in (tmp_path / "run").iterdir()]


def test_a_run_without_an_estimate_stops_at_run_max_steps(tmp_path, probe_scene):
    """A scene that cannot say how long it runs (ProbeScene: 10 steps) is bounded in the run itself."""
    results = run_scene("probe", {"then": "finish"}, PAPER, tmp_path, rerun=False, max_steps=5)
    assert results["complete"] is False and "10 steps > run.max_steps = 5" in results["error"]


@pytest.mark.parametrize("value, fragment", [
    (1e300, "material.fjf.shear_modulus = 1e+300 is beyond what the kernels' float32 holds"),
    (10**400, "(401 characters) is beyond what the kernels' float32 holds"),  # float() raised OverflowError
    (10**5000, "<a whole number of 5001 digits>"),  # repr() raised ValueError
    ("9" * 100_000, "(100002 characters) is beyond what the kernels' float32 holds"),  # echoed whole
    ("x" * 100_000, "(100002 characters) is not a number"),
], ids=["1e300", "400 digits", "5000 digits", "100 kB digits", "100 kB text"])
def test_a_number_no_simulation_can_hold_is_refused_in_one_short_line(value, fragment):
    cfg = {**PAPER, "fjf": {**PAPER["fjf"], "shear_modulus": value}}
    with pytest.raises(ParameterError) as err:
        materials_from_config(cfg)
    assert fragment in str(err.value) and len(str(err.value)) < 300


def test_the_largest_seed_gives_a_calibration_its_replicate_seeds(tmp_path):
    from fjfsim.runs.batch import replicate_seeds

    assert replicate_seeds(np.zeros((1, 2)), 2, 2**63 - 1).tolist() == [[2**63 - 1, 0]]  # OverflowError before


def test_a_model_larger_than_the_memory_is_refused_before_anything_is_allocated(tmp_path, monkeypatch):
    """10 million fruit in a 10 m cylinder used to end in Warp's 'Failed to allocate 800000000 bytes'."""
    import psutil

    from fjfsim.model import check_model_memory

    monkeypatch.setattr(psutil, "virtual_memory", lambda: type("Memory", (), {"available": 10**9})())
    with pytest.raises(UserError, match=r"the model would need ~102 GB \(50000000 spheres.*lower scene.n_particles"):
        check_model_memory(50_000_000, 0)
    b = ModelBuilder(paper_calibrated_materials())
    b.add_clump(shapes.sphere(0.01), "fjf", (0, 0, 0))
    with pytest.raises(UserError, match="the model would need"):
        b.finalize("cpu", sphere_capacity=50_000_000)
    with pytest.raises(UserError, match=r"scene.cylinder_segments = 10000000 must be a whole number in \[8, 4096\]"):
        run_scene("repose", {"cylinder_segments": 10_000_000}, PAPER, tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("overrides, fragment", [
    (("task=measure", "task.file=missing.npz"), "missing.npz"),
    (("task=measure", "task.file=heap.csv", "task.length_unit_m=0"), "task.length_unit_m = 0 is outside the allowed"),
    (("task=measure", "task.file=heap.csv", "task.floor_z_m=nan"), "task.floor_z_m = nan is outside the allowed"),
    (("task=measure", "task.file=heap.csv", "task.views=1000000"), "task.views = 1000000 must be a whole number in"),
    (("task=diagnose", "data=missing.yaml", "diagnosis.store=null"), "missing.yaml"),
])
def test_a_measure_or_diagnose_refusal_names_the_setting_in_error_json(tmp_path, overrides, fragment):
    """error.json held only 'the task exited with status 2'; now the refusal's own line (and no traceback)."""
    (tmp_path / "heap.csv").write_text("x,y,z,radius\n0,0,0.01,0.01\n")
    done = subprocess.run([sys.executable, "-m", "fjfsim.cli", *overrides, f"hydra.run.dir={tmp_path / 'run'}"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    record = json.loads((tmp_path / "run" / "error.json").read_text())
    assert record["exit_status"] == 2 and fragment in record["error"], record
    assert "Traceback" not in done.stderr


def test_a_pair_given_under_both_of_its_names_is_refused():
    cfg = {**PAPER, "steel_fjf": dict(PAPER["fjf_steel"])}
    with pytest.raises(ParameterError, match="material.steel_fjf and material.fjf_steel are one contact pair, given"):
        materials_from_config(cfg)


def test_a_key_given_twice_in_a_users_yaml_is_refused_naming_it(tmp_path):
    """YAML lets the later value win silently: `mean` twice in measured data, `density` twice in a material."""
    from fjfsim.diagnosis import DataError, load_dataset
    from fjfsim.materials import read_material_file

    data = repose_target(tmp_path, 29.85)
    data.write_text(data.read_text().replace("    mean: 29.85\n", "    mean: 29.85\n    mean: 31.0\n"))
    with pytest.raises(DataError, match="key 'mean' is given twice"):
        load_dataset(data)
    material = tmp_path / "mine.yaml"
    material.write_text(_material_yaml().replace("  density:", "  density: 1.0\n  density:", 1))
    with pytest.raises(ParameterError, match="key 'density' is given twice"):
        read_material_file(material)


def test_measured_data_is_read_bounded_and_without_a_byte_order_mark(tmp_path):
    """/dev/zero has st_size 0 and no end (it was read for ever); a spreadsheet's 'CSV UTF-8' starts with a BOM
    (it gave "missing column(s) ['scene']; found ['\\ufeffscene', ...]")."""
    from fjfsim.diagnosis import DataError, load_dataset

    with pytest.raises(DataError, match="measured-data file /dev/zero is larger than"):
        load_dataset("/dev/zero")
    csv_text = "scene,observable,mean,sd,n,provenance\nrepose,angle_of_repose_deg,29.85,1.0,3,a test\n"
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf" + csv_text.encode())
    (tmp_path / "plain.csv").write_text(csv_text)
    assert load_dataset(tmp_path / "bom.csv").rows == load_dataset(tmp_path / "plain.csv").rows


def test_the_short_probe_table_ends_each_bad_input_with_its_documented_status(capsys):
    """tools/probe_inputs.py's short table (the long one is a benchmark): every row's status as expected."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("probe_inputs", TESTS.parent / "tools" / "probe_inputs.py")
    probe_inputs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe_inputs)
    assert probe_inputs.main([]) == 0, capsys.readouterr()
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == len(probe_inputs.SHORT) and all(line.split()[0] == "2" for line in printed)


def test_a_reused_sweep_folder_reports_this_sweeps_jobs_only(tmp_path):
    """Sweep 1 (3 jobs) then sweep 2 (2 jobs, its job 1 refused) in one folder: collect calls job 1 failed, not
    complete with sweep 1's measurement (a refusal leaves the old results.json); sweep 2 lists only its own
    failed job: sweep 1's job 2 failed too, but long before."""
    import csv

    sweep = tmp_path / "S"
    first = subprocess.run([sys.executable, "-m", "fjfsim.cli", "-m", *IMPACT_QUICK, "seed=0,1,x",
                            "hydra/launcher=basic", f"hydra.sweep.dir={sweep}"], cwd=tmp_path, capture_output=True,
                           text=True, timeout=300)
    assert first.returncode == 2 and _results(sweep / "1")["complete"] is True, first.stderr
    time.sleep(1.5)
    second = subprocess.run([sys.executable, "-m", "fjfsim.cli", "-m", *IMPACT_QUICK,
                             "material.fjf_steel.restitution=0.5,1.2", "hydra/launcher=basic",
                             f"hydra.sweep.dir={sweep}"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert second.returncode == 2 and "1 of 2 jobs failed" in second.stderr, second.stderr
    _run_task(tmp_path / "c", "task=collect", f"task.dir={sweep}")
    with open(tmp_path / "c" / "results.csv") as f:
        status = {r["material.fjf_steel.restitution"] or r["seed"]: r["status"] for r in csv.DictReader(f)}
    assert status["0.5"] == "complete" and status["1.2"] == "failed", status


IMPACT_QUICK = ("+scene=impact", "output.rerun=false", "output.final_state=false", "output.progress_interval_s=0")


def test_a_store_of_another_schema_or_version_or_with_a_damaged_row_is_refused_naming_it(tmp_path):
    """A foreign table gave 'no such column: key'; a version-99 store was used and relabelled 1; a row of bad
    JSON gave a parser message without the store's name."""
    import sqlite3

    from fjfsim.runs.store import ResultStore, simulation_spec

    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as db:
        db.execute("CREATE TABLE simulations (id INTEGER, value TEXT)")
    with pytest.raises(ValueError, match=r"foreign.sqlite .*not an fjfsim result store: its table 'simulations' has"):
        ResultStore(foreign)
    future = tmp_path / "future.sqlite"
    ResultStore(future)
    with sqlite3.connect(future) as db:
        db.execute("PRAGMA user_version = 99")
    with pytest.raises(ValueError, match="future.sqlite .*schema version 99; this fjfsim reads version 1"):
        ResultStore(future)
    with sqlite3.connect(future) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == 99  # not relabelled
    damaged = tmp_path / "damaged.sqlite"
    store = ResultStore(damaged)
    key = store.put(simulation_spec("impact", {}, {}, seed=0, rayleigh_fraction=0.1), "ok", results={"x": 1})
    with sqlite3.connect(damaged) as db:
        db.execute("UPDATE simulations SET results = '{not json' WHERE key = ?", (key,))
    with pytest.raises(ValueError, match=f"result store {damaged}: the row of simulation {key[:16]} is damaged"):
        store.get(key)


def test_a_damaged_final_state_file_is_refused_in_one_line(tmp_path):
    """No format_version gave a KeyError, 'abc' a message without the field; a 0.5 MB file whose array header
    declares 15.6 GiB a MemoryError (NumPy allocates what the header says)."""
    import io
    import zipfile

    from fjfsim.io.state_file import FORMAT_NAME, FORMAT_VERSION, read_final_state

    np.savez(tmp_path / "old.npz", format=np.array(FORMAT_NAME))
    with pytest.raises(ValueError, match="old.npz: no format_version; this fjfsim reads .* format_version 1"):
        read_final_state(tmp_path / "old.npz")
    np.savez(tmp_path / "abc.npz", format=np.array(FORMAT_NAME), format_version=np.array("abc"))
    with pytest.raises(ValueError, match="abc.npz: an unreadable format_version"):
        read_final_state(tmp_path / "abc.npz")
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (700_000_000, 3)})
    with zipfile.ZipFile(tmp_path / "forged.npz", "w") as archive:
        for name, value in (("format", np.array(FORMAT_NAME)), ("format_version", np.array(FORMAT_VERSION))):
            buffer = io.BytesIO()
            np.save(buffer, value)
            archive.writestr(f"{name}.npy", buffer.getvalue())
        archive.writestr("sphere_position.npy", header.getvalue() + bytes(500_000))
        for name in ("sphere_radius", "sphere_clump_id", "clump_id", "clump_position", "clump_orientation",
                     "clump_velocity", "clump_angular_velocity", "metadata"):
            buffer = io.BytesIO()
            np.save(buffer, np.zeros(1))
            archive.writestr(f"{name}.npy", buffer.getvalue())
    with pytest.raises(ValueError, match=r"field sphere_position declares 15.6 GiB .* the file is damaged"):
        read_final_state(tmp_path / "forged.npz")


def test_an_impact_faster_than_the_speed_limit_is_refused_before_simulating(tmp_path):
    """80 m/s is in the scene's range but over solver.max_speed_m_s = 50: it 'blew up at step 1', advising the
    time step or the material. Refused naming both settings; with the limit raised, refused for the overlap the
    paper's fruit would reach (3 radii); 12 m/s, under both limits, runs to its end."""
    with pytest.raises(UserError, match=r"scene.impact_speed_m_s = 80 is faster than solver.max_speed_m_s = 50"):
        run_scene("impact", {"impact_speed_m_s": 80.0}, PAPER, tmp_path / "refused")
    assert not (tmp_path / "refused").exists()
    with pytest.raises(UserError, match=r"Hertz overlap .* 80 m/s .* 3.06 of the smallest sphere radius"):
        run_scene("impact", {"impact_speed_m_s": 80.0}, PAPER, tmp_path / "run", rerun=False,
                  solver={"max_speed_m_s": 100.0})  # with the limit raised: the paper's fruit would overlap 3 radii
    results = run_scene("impact", {"impact_speed_m_s": 6.0}, PAPER, tmp_path / "fast", rerun=False,
                        solver={"max_speed_m_s": 100.0})  # the step sized for the speed: the contact is resolved
    assert results["complete"], results["error"]


def _one_row(tmp_path, row: str) -> Path:
    path = tmp_path / "data.yaml"
    path.write_text("provenance: a test\nmeasurements:\n  - scene: impact\n    observable: restitution_measured\n"
                    + row)
    return path


@pytest.mark.parametrize("row, fragment", [
    ("    mean: 0.5\n    sd: 0.01\n    n: 1e300\n", "n = '1e300' must be a whole number of repeats in [1, 1000000]"),
    ("    mean: " + "9" * 5000 + "\n    sd: 0.01\n    n: 3\n", "is not valid YAML: 'a number of more than 4300 digits'"),
    ("    conditions: {impact_speed_m_s: 1.0}\n    scene.impact_speed_m_s: 2.0\n    mean: 0.5\n    sd: 0.01\n    n: 3\n",
     "condition scene.impact_speed_m_s is set twice"),
], ids=["n 1e300", "5000-digit mean", "condition twice"])
def test_measured_data_refuses_absurd_repeats_huge_numbers_and_a_condition_set_twice(tmp_path, row, fragment):
    from fjfsim.diagnosis import DataError, load_dataset

    with pytest.raises(DataError) as err:
        load_dataset(_one_row(tmp_path, row))
    assert fragment in str(err.value) and len(str(err.value)) < 400


def test_a_condition_spelt_as_quoted_digits_is_the_number(tmp_path):
    """'1_0' (quoted) is 10, as a CSV cell reads it: two rows at '1_0' and 10 are one condition."""
    from fjfsim.diagnosis import load_dataset

    quoted = load_dataset(_one_row(tmp_path, "    conditions: {impact_speed_m_s: '1_0'}\n    mean: 0.5\n    sd: 0.01\n"
                                             "    n: 3\n")).rows[0]
    assert quoted.conditions == {"impact_speed_m_s": 10.0}


@pytest.mark.parametrize("override, fragment", [
    ("material=2024", "error: material=2024: a material is chosen by the name of its config"),
    ("seed=" + "9" * 5000, "(5000 characters) is outside the allowed range [0, 2^63 - 1]"),
], ids=["group by number", "5000-digit seed"])
def test_a_choice_or_number_hydra_cannot_parse_is_refused_without_a_traceback(tmp_path, override, fragment):
    done = subprocess.run([sys.executable, "-m", "fjfsim.cli", *IMPACT_QUICK, override,
                           f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and fragment in done.stderr and "Traceback" not in done.stderr, done.stderr[-3000:]


def test_rerun_logs_without_ansi_codes_when_stderr_is_not_a_terminal(tmp_path):
    """Rerun's own disk-full lines ('[2m...[33m WARN') went into logs with colour codes; NO_COLOR turns them off."""
    script = ("import atexit, os, sys\nsys.argv = ['fjfsim', 'seed=x', '+scene=impact', 'hydra.run.dir=run']\n"
              "atexit.register(lambda: print('NO_COLOR=' + str(os.environ.get('NO_COLOR')), file=sys.stderr))\n"
              "from fjfsim.cli import main\nmain()\n")
    env = {k: v for k, v in os.environ.items() if k != "NO_COLOR"}
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env=env)
    assert done.returncode == 2 and "NO_COLOR=1" in done.stderr, done.stderr[-2000:]

"""Checkpoints and restart: a run continued from a checkpoint is bitwise the run that went straight through;
the repose heap goes on from its filled state with another material; bad checkpoints are refused before
anything is simulated."""

import json
import shutil

import numpy as np
import pytest

from fjfsim import __version__, shapes
from fjfsim.errors import UserError
from fjfsim.io.checkpoint import read_checkpoint, restore_checkpoint, write_checkpoint
from fjfsim.model import ModelBuilder, Wall
from fjfsim.runner import run_scene
from fjfsim.simulation import Simulation, time_step
from fjfsim_scenes._geometry import plate
from shipped import default_material, default_materials

TINY_HEAP = {"n_particles": 12, "cylinder_inner_diameter_m": 0.09, "cylinder_height_m": 0.2,
             "fill_region_height_m": 0.08, "generation_rate_per_s": 3000.0, "lift_speed_m_s": 0.2,
             "min_settle_s": 0.05, "max_fill_settle_s": 0.3, "max_final_settle_s": 0.3, "views": 2,
             "allow_unmeasurable": True}
"""A 12-fruit "heap" (a few fruit on the disc, not a heap by the sanity rule, so its angle is asked for anyway):
every phase of the repose scene in ~0.9 s simulated."""


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The tiny heap run straight through, a checkpoint every 0.05 s simulated."""
    out = tmp_path_factory.mktemp("straight")
    results = run_scene("repose", TINY_HEAP, default_material(), out, rerun=False, checkpoint_interval_s=0.05)
    assert results["complete"], results["error"]
    return out, results


def checkpoint_in(folder, phase):
    """The first checkpoint of ``folder`` taken in ``phase``."""
    return next(p for p in sorted((folder / "checkpoints").glob("checkpoint_*.npz")) if read_checkpoint(p).phase == phase)


def final_arrays(folder):
    with np.load(folder / "final_state.npz") as f:
        return {k: f[k] for k in f.files if k != "metadata"}


@pytest.mark.parametrize("phase", ["settle before the lift", "lift", "settle the heap"])
def test_a_heap_continued_from_a_checkpoint_is_bitwise_the_heap_run_straight_through(straight, tmp_path, phase):
    out, results = straight
    checkpoint = checkpoint_in(out, phase)
    assert 0.0 < read_checkpoint(checkpoint).time < results["sim_time_s"]
    again = run_scene("repose", TINY_HEAP, default_material(), tmp_path, rerun=False, init_checkpoint=checkpoint)
    expected, got = final_arrays(out), final_arrays(tmp_path)
    for key in expected:
        assert np.array_equal(expected[key], got[key]), key
    assert again["steps"] == results["steps"] and again["sim_time_s"] == results["sim_time_s"]
    assert again["angle_of_repose_deg"] == results["angle_of_repose_deg"]
    assert again["restart"] == {"checkpoint": str(checkpoint), "phase": phase,
                                "sim_time_s": read_checkpoint(checkpoint).time, "material_changed": {}}


@pytest.mark.parametrize("fill", ["pour", "place"])
def test_a_heap_continued_from_a_checkpoint_taken_during_the_fill_is_bitwise_the_heap_run_straight_through(tmp_path,
                                                                                                        fill):
    """Issue 22: the fill could not be resumed (the factory's state -- what it inserted and drew, its random generator,
    when each clump was laid -- was not checkpointed); a run stopped during it now goes on as it would have."""
    # ~0.1 s of filling, 24 fruit. The restart is under test, not the heap: whether so small a pile measures as a heap
    # changes with any change of the trajectory (20 placed fruit stopped measuring in 0.3.2, 24 in 0.3.3), and one
    # that cannot be measured must be one the continued run cannot measure either, bit for bit.
    slow = {**TINY_HEAP, "n_particles": 24, "fill": fill, "generation_rate_per_s": 250.0, "place_rate_per_s": 250.0}
    out = tmp_path / "straight"
    results = run_scene("repose", slow, default_material(), out, rerun=False, checkpoint_interval_s=0.02)
    assert results["complete"] or "cannot be measured" in results["error"], results["error"]
    checkpoint = checkpoint_in(out, "fill")
    state = read_checkpoint(checkpoint).phase_state["factory"]
    assert 0 < state["inserted"] < slow["n_particles"]  # taken with fruit still to come
    again = run_scene("repose", slow, default_material(), tmp_path / "again", rerun=False, init_checkpoint=checkpoint)
    expected, got = final_arrays(out), final_arrays(tmp_path / "again")
    for key in expected:
        assert np.array_equal(expected[key], got[key]), key
    assert again["steps"] == results["steps"]
    assert again.get("angle_of_repose_deg") == results.get("angle_of_repose_deg")  # (None for both: no heap)
    assert (again["complete"], again["error"]) == (results["complete"], results["error"])


def test_fill_once_lift_many_another_material_goes_on_from_the_filled_state_and_is_recorded(straight, tmp_path):
    out, results = straight
    filled = out / "checkpoints" / "filled.npz"
    assert read_checkpoint(filled).time == results["lift_start_s"]
    material = default_material()
    material["fjf_steel"]["static_friction"] = 0.9
    lift = run_scene("repose", TINY_HEAP, material, tmp_path, rerun=False, init_checkpoint=filled)
    assert lift["complete"], lift["error"]
    assert lift["lift_start_s"] == results["lift_start_s"] and lift["fill_height_m"] == results["fill_height_m"]
    assert lift["restart"]["material_changed"] == {
        "fjf_steel.static_friction": [default_material()["fjf_steel"]["static_friction"], 0.9]}
    assert not np.array_equal(final_arrays(out)["sphere_position"], final_arrays(tmp_path)["sphere_position"])


def moving_plate_simulation():
    """Two layers of jujube clumps dropped on a plate that slides at 10 mm/s."""
    b = ModelBuilder(default_materials())
    b.add_wall(Wall.from_trimesh("plate", plate(0.3, 0.3), "steel"))
    shape = shapes.jujube(0.025, 0.018)
    for i in range(9):
        b.add_clump(shape, "fjf", (0.03 * (i % 3) - 0.03 + 0.004 * (i // 3), 0.03 * (i // 3) - 0.03, 0.012 + 0.01 * i))
    model = b.finalize("cpu", body_capacity=12, sphere_capacity=60)
    sim = Simulation(model, time_step(model, 0.11, materials=["fjf"]))
    sim.set_wall_motion("plate", velocity=(0.01, 0.0, 0.0))
    return sim


def test_a_simulation_put_back_from_its_checkpoint_steps_bitwise_as_the_original(tmp_path):
    """Engine level: walls moving (their prescribed motion is in the checkpoint), bodies removed, contacts."""
    a, b = moving_plate_simulation(), moving_plate_simulation()
    for sim in (a, b):
        sim.step(800)
        sim.remove_bodies([3])
        sim.step(400)
    write_checkpoint(b, tmp_path / "c.npz", scene="test", phase="p", phase_state={}, scene_params={}, material={},
                     seed=0)
    c = moving_plate_simulation()
    c.set_wall_motion("plate", velocity=(0.0, 0.0, 0.0))  # the checkpoint's motion must replace it
    restore_checkpoint(c, read_checkpoint(tmp_path / "c.npz"))
    a.step(600)
    c.step(600)
    for field in ("position", "orientation", "velocity", "angular_velocity"):
        assert np.array_equal(a.body(field), c.body(field)), field
    assert np.array_equal(a.wall_pose("plate")[0], c.wall_pose("plate")[0])
    assert a.time == c.time and a.steps == c.steps and np.array_equal(a.model.active_mask(), c.model.active_mask())


def rewritten(source, target, **metadata):
    """A copy of checkpoint ``source`` with metadata entries replaced."""
    with np.load(source) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays.pop("metadata")))
    meta.update(metadata)
    np.savez(target, metadata=np.array(json.dumps(meta)), **arrays)
    return target


@pytest.mark.parametrize("change, fragments", [
    ({"fjfsim_version": "0.0.1"}, ["written by fjfsim 0.0.1, scene 'repose'", f"this run is fjfsim {__version__}"]),
    ({"scene": "groove"}, ["scene 'groove'", "this run is fjfsim", "scene 'repose'"]),
    ({"phase": "pour"}, ["taken in the phase 'pour'", "goes on from the phases 'fill', 'settle before the lift'"]),
])
def test_a_checkpoint_of_another_version_scene_or_phase_is_refused_naming_both(straight, tmp_path, change, fragments):
    source = straight[0] / "checkpoints" / "filled.npz"
    other = rewritten(source, tmp_path / "other.npz", **change)
    with pytest.raises(UserError) as err:
        run_scene("repose", TINY_HEAP, default_material(), tmp_path / "run", init_checkpoint=other)
    for fragment in fragments:
        assert fragment in str(err.value)
    assert not (tmp_path / "run").exists()


def test_a_damaged_checkpoint_or_another_geometry_is_refused_in_one_line_before_simulating(straight, tmp_path):
    source = straight[0] / "checkpoints" / "filled.npz"
    torn = tmp_path / "torn.npz"
    torn.write_bytes(source.read_bytes()[: source.stat().st_size // 2])
    with pytest.raises(UserError) as err:
        run_scene("repose", TINY_HEAP, default_material(), tmp_path / "run", init_checkpoint=torn)
    assert str(err.value).startswith("init.checkpoint: ") and "damaged" in str(err.value)
    assert "\n" not in str(err.value) and not (tmp_path / "run").exists()
    shutil.copy(source, tmp_path / "c.npz")
    with pytest.raises(UserError, match=r"scene.cylinder_height_m = 0.25 differs from the checkpoint's 0.2"):
        run_scene("repose", {**TINY_HEAP, "cylinder_height_m": 0.25}, default_material(), tmp_path / "run",
                  init_checkpoint=tmp_path / "c.npz")
    heavier = default_material()
    heavier["fjf"]["density"] = 900.0
    with pytest.raises(UserError, match=r"material.fjf.density = 900.0 differs from the checkpoint's"):
        run_scene("repose", TINY_HEAP, heavier, tmp_path / "run", init_checkpoint=tmp_path / "c.npz")


@pytest.mark.parametrize("setting", ["checkpoint_interval_s", "vtk_interval_s"])
@pytest.mark.parametrize("value", [0, -0.1])
def test_an_output_interval_at_or_below_zero_is_refused_naming_it(tmp_path, setting, value):
    with pytest.raises(UserError, match=rf"output.{setting} = {value} is outside the allowed range \(0, inf\)"):
        run_scene("impact", {}, default_material(), tmp_path / "run", **{setting: value})
    assert not (tmp_path / "run").exists()


def test_a_scene_that_names_no_phase_to_resume_refuses_every_checkpoint(straight, tmp_path):
    groove = rewritten(straight[0] / "checkpoints" / "filled.npz", tmp_path / "groove.npz", scene="groove")
    with pytest.raises(UserError, match=r"^init.checkpoint: scene 'groove' cannot go on from a checkpoint"):
        run_scene("groove", {}, default_material(), tmp_path / "run", init_checkpoint=groove)
    assert not (tmp_path / "run").exists()


def piled_clumps_on_a_moving_plate():
    """Three stacks of jujube clumps (one laid across two) on a plate sliding at 10 mm/s: clumps resting on clumps."""
    b = ModelBuilder(default_materials())
    b.add_wall(Wall.from_trimesh("plate", plate(0.4, 0.3), "steel"))
    shape = shapes.jujube(0.0287, 0.0219)
    across = (0.0, 0.0, 0.7071068, 0.7071068)  # a quarter turn about z
    for x in (-0.1, 0.0, 0.1):
        b.add_clump(shape, "fjf", (x - 0.012, 0.0, 0.011), orientation=across)
        b.add_clump(shape, "fjf", (x + 0.012, 0.0, 0.011), orientation=across)
        b.add_clump(shape, "fjf", (x, 0.0, 0.034))
    model = b.finalize("cpu", body_capacity=12, sphere_capacity=60)
    sim = Simulation(model, time_step(model, 0.11, materials=["fjf"]))
    sim.set_wall_motion("plate", velocity=(0.01, 0.0, 0.0))
    return sim


def test_a_version_1_checkpoint_with_its_pair_list_in_rows_goes_on_with_every_contact_and_its_history():
    """fjfsim 0.3.1 wrote its pair list in rows as wide as the fullest (checkpoint format 1); the compressed list of
    format 2 is the same entries one row after the other. A format-1 checkpoint (tests/data, written by 0.3.1 with
    tests/data/checkpoint_v1_moving_plate.py), read and put back, steps bit for bit as the same state with its rows
    packed here by hand, sphere by sphere; with the histories dropped the clumps resting on the moving plate go
    elsewhere. (Until the tangential spring's half step was fixed the run also matched what 0.3.1 wrote down 600
    steps on, tests/data/checkpoint_v1_moving_plate_600_steps_on.npz; the law has changed since.)"""
    import dataclasses
    from pathlib import Path

    data = Path(__file__).parent / "data"
    checkpoint = read_checkpoint(data / "checkpoint_v1_moving_plate.npz")
    with np.load(checkpoint.path) as raw:
        assert int(raw["format_version"]) == 1
        rows, histories, counts = raw["contacts.pair_index"], raw["contacts.pair_history"], raw["contacts.pair_count"]
    assert (checkpoint.arrays["contacts.pair_index"] < 0).sum() >= 3  # clump-clump contacts under way, with history
    def with_force(h):  # format 3's history: the last tangential force (zero) after the base law's first 8 values
        return np.concatenate([h[:8], np.zeros(3, h.dtype), h[8:]])

    entries = [(rows[s, k], histories[s, k]) for s in range(len(counts)) for k in range(counts[s])]
    by_hand = dict(checkpoint.arrays)
    by_hand["contacts.pair_index"] = np.array([e for e, _ in entries], dtype=rows.dtype)
    by_hand["contacts.pair_history"] = np.array([with_force(h) for _, h in entries], dtype=histories.dtype)
    by_hand["contacts.pair_start"] = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(counts.dtype)
    forgetful = dict(by_hand)
    forgetful["contacts.pair_index"] = np.where(by_hand["contacts.pair_index"] < 0, -1 - by_hand["contacts.pair_index"],
                                                by_hand["contacts.pair_index"])
    forgetful["contacts.pair_history"] = np.zeros_like(by_hand["contacts.pair_history"])

    def six_hundred_steps_from(arrays):
        sim = piled_clumps_on_a_moving_plate()
        restore_checkpoint(sim, dataclasses.replace(checkpoint, arrays=arrays))
        sim.step(600)
        return {field: sim.body(field).astype(float) for field in ("position", "velocity", "angular_velocity")}

    read, packed, dropped = (six_hundred_steps_from(a) for a in (checkpoint.arrays, by_hand, forgetful))
    for field in read:
        assert np.array_equal(read[field], packed[field]), field
    assert np.abs(dropped["position"] - read["position"]).max() > 1e-6


def test_a_checkpoint_whose_pair_rows_run_past_its_entries_is_refused_as_damaged(tmp_path):
    """The compressed list's rows are start[i] .. start[i] + count[i]: a file whose rows point past its entries would
    have the force kernel read outside the list; it is refused when read."""
    sim = piled_clumps_on_a_moving_plate()
    sim.step(3000)
    write_checkpoint(sim, tmp_path / "c.npz", scene="test", phase="p", phase_state={}, scene_params={}, material={},
                     seed=0)
    with np.load(tmp_path / "c.npz") as f:
        arrays = {k: f[k] for k in f.files}
    assert int(arrays["format_version"]) == 4 and arrays["contacts.pair_count"].sum() > 0
    arrays["contacts.pair_start"][np.flatnonzero(arrays["contacts.pair_count"])[0]] = len(arrays["contacts.pair_index"])
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError, match="damaged checkpoint.*pair list"):
        read_checkpoint(tmp_path / "bad.npz")
    read_checkpoint(tmp_path / "c.npz")  # the file as written is whole


def test_the_frozen_force_bench_times_a_checkpointed_state_without_advancing_it(straight):
    """tools/frozen_forces.py (the kernel A/B of docs/benchmarks.md): a lift state of the tiny heap restored,
    two steps taken, then the force launch alone, repeated on that state; it reports the contacts it evaluates."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("frozen_forces", Path(__file__).parents[1] / "tools" / "frozen_forces.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out, _ = straight
    row = tool.frozen_force_launch(checkpoint_in(out, "lift"), steps=2, launches=3, repeats=2)
    assert row["scene"] == "repose" and row["bodies"] == TINY_HEAP["n_particles"]
    assert row["force_launch_us"] > 0 and len(row["repeats_us"]) == 2
    assert row["list_entries"] >= row["touching_pairs"] > 0 and row["wall_contacts"] > 0
    assert tool.main([str(out / "no_such_checkpoint.npz")]) == 2  # a bad path: one line, exit 2

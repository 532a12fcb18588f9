"""Non-physical input stops before simulating, naming the parameter and its range; blow-ups stop cleanly."""

import numpy as np
import pytest

from fjfsim import shapes
from fjfsim.materials import ParameterError, materials_from_config, paper_calibrated_materials
from fjfsim.model import ModelBuilder
from fjfsim.shipped import shipped_config
from fjfsim.simulation import Simulation, SimulationBlowUp, time_step
from fjfsim.solver import Solver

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
    ],
)
def test_non_physical_material_is_rejected_with_its_name_and_range(path, value, fragment):
    cfg = {k: dict(v) for k, v in PAPER.items()}
    name, key = path.split(".")
    cfg[name][key] = value
    with pytest.raises(ParameterError) as err:
        materials_from_config(cfg)
    assert fragment in str(err.value)


def test_material_config_structure_errors():
    with pytest.raises(ParameterError, match="missing"):
        materials_from_config({"fjf": {"density": 800.0, "poisson": 0.3}})
    with pytest.raises(ParameterError, match="<solid>_<solid>"):
        materials_from_config({**PAPER, "fjf_rubber": {"restitution": 0.5, "static_friction": 0.5, "rolling_friction": 0.0}})
    with pytest.raises(ParameterError, match="has keys"):
        materials_from_config({**PAPER, "fjf": {"density": 800.0, "colour": "red"}})


def test_any_pair_a_config_defines_is_used():
    cfg = {**PAPER, "rubber": {"density": 1100.0, "poisson": 0.45, "shear_modulus": 1e6},
           "fjf_rubber": {"restitution": 0.6, "static_friction": 0.9, "rolling_friction": 0.01}}
    table = materials_from_config(cfg)
    assert table.pair("rubber", "fjf").static_friction == 0.9


@pytest.mark.parametrize("fraction", [0.0, -0.1, 0.6, float("inf")])
def test_unstable_time_step_fraction_is_rejected(fraction):
    b = ModelBuilder(paper_calibrated_materials())
    b.add_clump(shapes.sphere(0.01), "fjf", (0, 0, 0))
    model = b.finalize("cpu")
    with pytest.raises(ParameterError, match="timestep.rayleigh_fraction"):
        time_step(model, fraction)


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
    sim = Simulation(model, Solver(model, 10 * time_step(model, 0.5)), max_speed=20.0, check_interval=10)
    with pytest.raises(SimulationBlowUp) as err:
        sim.step(5000)
    msg = str(err.value)
    assert "blew up at step" in msg and "particle" in msg and "timestep.rayleigh_fraction" in msg
    assert 0 <= err.value.body < 8
    assert np.isfinite(sim.body("position")).all() and np.isfinite(sim.body("velocity")).all()
    assert np.linalg.norm(sim.body("velocity"), axis=1).max() <= 20.0
    assert sim.steps % 10 == 0 and sim.steps < err.value.step  # rolled back to the last checked state

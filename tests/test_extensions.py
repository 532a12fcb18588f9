"""Model extensions (contact sub-model plugins) against theory, and their neutral values against the base law."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

from fjfsim import rotations, shapes
from fjfsim.extensions import available_extensions, extension_settings, load_extension, material_with_extensions
from fjfsim.checks import ParameterError
from fjfsim.materials import effective_young, materials_from_config
from fjfsim.model import ModelBuilder, Wall
from fjfsim.runner import run_scene
from fjfsim.simulation import Simulation, time_step
from fjfsim_extensions.cohesion import cohesion_force_reference
from fjfsim_extensions.speed_restitution import restitution_reference
from fjfsim_scenes._geometry import plate
from plugin_package import fjfsim, plugin_package
from shipped import default_material

MATERIAL = default_material()
FJF_STEEL = MATERIAL["fjf_steel"]  # the shipped fruit-steel contact: restitution, static and rolling friction
G = 9.81


def run(scene, params, extensions=None, tmp_path=None, **kw):
    material = material_with_extensions(MATERIAL, extensions)
    return run_scene(scene, params, material, tmp_path, rerun=False, final_state=False, **kw)


@pytest.mark.quick
def test_four_built_in_extensions_are_registered_with_a_neutral_value_inside_their_range():
    assert {"cohesion", "kinetic_friction", "epsd_rolling", "speed_restitution"} <= set(available_extensions())
    for name in available_extensions():
        ext = load_extension(name)
        assert 1 <= len(ext.parameters) <= 2
        for p in ext.parameters:
            assert p.low <= p.neutral <= p.high and p.low <= p.default <= p.high
        assert any(p.fitted for p in ext.parameters)


@pytest.mark.parametrize("name", ["cohesion", "kinetic_friction", "epsd_rolling", "speed_restitution"])
def test_extension_at_its_neutral_value_reproduces_the_base_model_exactly(name, tmp_path):
    """A flat three-sphere clump lands on a tilted plate, slides and rolls: every slot is exercised."""
    ext = load_extension(name)
    params = {"incline_deg": 25.0, "duration_s": 0.15}
    base = run("incline", params, None, tmp_path / "base")
    neutral = run("incline", params, {name: ext.neutral}, tmp_path / "neutral")
    assert base["complete"] and neutral["complete"]
    for key in ("acceleration_m_s2", "drift_m"):
        assert neutral[key] == base[key], key


def small_pile(extensions, n=40, seed=3):
    rng = np.random.default_rng(seed)
    b = ModelBuilder(materials_from_config(material_with_extensions(MATERIAL, extensions)))
    b.add_wall(Wall.from_trimesh("floor", plate(0.3, 0.3), "steel"))
    for k in range(n):
        c = np.array([0.034 * (k % 4 - 1.5), 0.034 * (k // 4 % 4 - 1.5), 0.02 + 0.034 * (k // 16)]) + rng.uniform(-2e-3, 2e-3, 3)
        q = rng.normal(size=4)
        b.add_clump(shapes.jujube(0.03, 0.022), "fjf", c, orientation=q / np.linalg.norm(q), velocity=rng.normal(0, 0.3, 3),
                    angular_velocity=rng.normal(0, 5, 3))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11))
    sim.run(0.12)
    return sim.body("position"), sim.body("angular_velocity")


@pytest.mark.parametrize("name", ["cohesion", "kinetic_friction", "epsd_rolling", "speed_restitution"])
def test_neutral_extension_leaves_a_colliding_clump_pile_bit_identical(name):
    """Clump-clump and clump-wall contacts with spin (rolling slot active) over 0.12 s."""
    x0, w0 = small_pile(None)
    x1, w1 = small_pile({name: load_extension(name).neutral})
    assert np.array_equal(x0, x1) and np.array_equal(w0, w1)


def test_speed_dependent_restitution_follows_its_power_law(tmp_path):
    """Measured e at 0.5, 2 and 4 m/s against e = e_0 (max(v, v_ref) / v_ref)^-alpha (e_0 the fruit-steel e)."""
    ext = {"speed_restitution": {"speed_exponent": 0.3, "reference_speed_m_s": 1.0}}
    for v in (0.5, 2.0, 4.0):  # a fine step (>= 40 steps a contact), as in the base law's restitution check
        r = run("impact", {"impact_speed_m_s": v}, ext, tmp_path / f"v{v}", rayleigh_fraction=0.03)
        expected = restitution_reference(FJF_STEEL["restitution"], 0.3, 1.0, v)
        assert r["restitution_measured"] == pytest.approx(expected, rel=0.025), v


def test_kinetic_friction_sets_the_sliding_acceleration_and_keeps_the_static_threshold(tmp_path):
    """A flat clump sliding on steel: a = g (sin theta - mu_k cos theta) with mu_k = r mu_s once v >> v_c;
    below the static friction angle atan(mu_s) it still does not slide."""
    ratio, mu_s = 0.5, FJF_STEEL["static_friction"]
    ext = {"kinetic_friction": {"kinetic_ratio": ratio, "decay_speed_m_s": 0.02}}
    theta = math.radians(25.0)
    r = run("incline", {"incline_deg": 25.0, "duration_s": 0.6}, ext, tmp_path / "slide")
    assert r["acceleration_m_s2"] == pytest.approx(G * (math.sin(theta) - ratio * mu_s * math.cos(theta)), rel=0.03)
    base = run("incline", {"incline_deg": 25.0, "duration_s": 0.6}, None, tmp_path / "base")
    assert base["acceleration_m_s2"] == pytest.approx(G * (math.sin(theta) - mu_s * math.cos(theta)), rel=0.03)
    held_deg = math.degrees(math.atan(mu_s)) - 2.0
    held = run("incline", {"incline_deg": held_deg, "duration_s": 0.4}, ext, tmp_path / "held")
    assert not held["slid"]


def test_epsd_rolling_at_its_plastic_limit_decelerates_like_the_constant_torque(tmp_path):
    """A sphere rolling down a steel incline: the EPSD spring saturates at mu_r R F_n, giving
    a = 5/7 g (sin theta - mu_r cos theta) (roll scene docstring), as the constant torque does."""
    mu_r = FJF_STEEL["rolling_friction"]
    params = {"incline_deg": 0.0, "duration_s": 1.5}
    r = run("roll", params, {"epsd_rolling": {"compliance": 0.444, "damping_ratio": 0.3}}, tmp_path / "epsd")
    assert r["complete"], r["error"]
    base = run("roll", params, None, tmp_path / "base")
    expected = -5.0 / 7.0 * G * mu_r
    assert base["acceleration_m_s2"] == pytest.approx(expected, rel=0.03)
    assert r["acceleration_m_s2"] == pytest.approx(expected, rel=0.03)


def test_epsd_rolling_spring_holds_a_sphere_against_a_small_torque_elastically():
    """Below the plastic limit the EPSD spring balances a constant applied torque at the rotation
    theta = M / k_r (k_r = k_n mu_r^2 R*^2 / c), where the constant torque only resists motion."""
    materials = materials_from_config(material_with_extensions(MATERIAL, {"epsd_rolling": {"compliance": 2.0, "damping_ratio": 1.0}}))
    b = ModelBuilder(materials)
    b.add_wall(Wall.from_trimesh("plate", plate(0.2, 0.2), "steel"))
    radius = 0.01
    b.add_clump(shapes.sphere(radius), "fjf", (0.0, 0.0, radius - 1e-5))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11))
    sim.run(0.3)  # settle
    fjf, steel = (materials.materials[materials.index(name)] for name in ("fjf", "steel"))
    E = effective_young(fjf, steel)
    weight = model.body_masses()[0] * G
    overlap = (weight / (4.0 / 3.0 * E * math.sqrt(radius))) ** (2.0 / 3.0)
    k_n = 2.0 * E * math.sqrt(radius * overlap)
    mu_r = FJF_STEEL["rolling_friction"]
    k_r = k_n * mu_r**2 * radius**2 / 2.0
    torque = 0.5 * mu_r * radius * weight  # half the plastic limit
    # apply the torque about +y through the step's external torque: torque = k_r theta at rest
    omega = []
    q0 = sim.body("orientation")[0].copy()
    for _ in range(int(0.4 / sim.dt)):
        t = sim.solver.loads.torque.numpy()  # the accumulator the next step's contact torques add to
        t[0] = (0.0, torque, 0.0)
        sim.solver.loads.torque.assign(t)
        sim.step()
        omega.append(sim.body("angular_velocity")[0, 1])
    q1 = sim.body("orientation")[0]
    angle = 2.0 * math.asin(min(1.0, np.linalg.norm(rotations.multiply(q1, rotations.conjugate(q0))[:3])))
    assert abs(omega[-1]) < 0.01  # held (a damped rocking that has died down), not rolling away
    assert angle == pytest.approx(torque / k_r, rel=0.05)


def test_cohesion_deepens_the_resting_overlap_to_the_force_balance():
    """A sphere resting on a plate: 4/3 E* sqrt(R) d^1.5 = m g + k_c pi R d (SJKR) at equilibrium."""
    energy_density = 1.0e5
    materials = materials_from_config(material_with_extensions(MATERIAL, {"cohesion": {"energy_density": energy_density}}))
    b = ModelBuilder(materials)
    b.add_wall(Wall.from_trimesh("plate", plate(0.2, 0.2), "steel"))
    radius = 0.01
    b.add_clump(shapes.sphere(radius), "fjf", (0.0, 0.0, radius))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11))
    sim.run(0.4)
    fjf, steel = (materials.materials[materials.index(name)] for name in ("fjf", "steel"))
    E = effective_young(fjf, steel)
    weight = model.body_masses()[0] * G
    expected = brentq(lambda d: 4 / 3 * E * math.sqrt(radius) * d**1.5 - weight - cohesion_force_reference(energy_density, radius, d),
                      1e-9, 1e-2)
    plain = (weight / (4 / 3 * E * math.sqrt(radius))) ** (2 / 3)
    overlap = radius - float(sim.body("position")[0, 2])
    assert overlap == pytest.approx(expected, rel=0.01)
    assert expected > 1.2 * plain  # the attraction is a real part of the balance


def test_strong_cohesion_holds_a_slow_fruit_that_would_otherwise_rebound(tmp_path):
    base = run("impact", {"impact_speed_m_s": 0.1}, None, tmp_path / "base")
    sticky = run("impact", {"impact_speed_m_s": 0.1}, {"cohesion": {"energy_density": 1.0e5}}, tmp_path / "sticky")
    assert base["restitution_measured"] > 0.3
    assert sticky["complete"] and sticky["stuck"] and sticky["restitution_measured"] == 0.0
    weaker = run("impact", {"impact_speed_m_s": 0.1}, {"cohesion": {"energy_density": 2.0e4}}, tmp_path / "weaker")
    assert 0.0 < weaker["restitution_measured"] < base["restitution_measured"]


@pytest.mark.quick
def test_bad_extension_settings_name_the_parameter_and_its_range():
    with pytest.raises(ParameterError, match=r"extension.cohesion.energy_density = -1.0 is outside the allowed range \[0, 100000\]"):
        extension_settings({"cohesion": {"energy_density": -1.0}})
    with pytest.raises(ParameterError, match="unknown extension 'glue'.*registered"):
        extension_settings({"glue": {}})
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['strength'\]; allowed: \['energy_density'\]"):
        extension_settings({"cohesion": {"strength": 1.0}})
    with pytest.raises(ParameterError, match=r"kinetic_ratio = 0.0 is outside"):
        materials_from_config(material_with_extensions(MATERIAL, {"kinetic_friction": {"kinetic_ratio": 0.0}}))


@pytest.mark.quick
def test_per_pair_override_applies_to_that_pair_only():
    materials = materials_from_config(material_with_extensions(
        MATERIAL, {"cohesion": {"energy_density": 1.0e4, "pairs": {"fjf_steel": {"energy_density": 3.0e4}}}}))
    b = ModelBuilder(materials)
    b.add_clump(shapes.sphere(0.01), "fjf", (0.0, 0.0, 0.05))
    model = b.finalize("cpu")
    table = model.pairs.cohesion_parameters.numpy()
    names = [m.name for m in materials.materials]
    n = len(names)
    f, s = names.index("fjf"), names.index("steel")
    assert table[f * n + f, 0] == 1.0e4 and table[f * n + s, 0] == 3.0e4 and table[s * n + f, 0] == 3.0e4


# -- command line and plugins ------------------------------------------------------------------

def test_extensions_are_switched_on_and_set_from_the_command_line(tmp_path):
    out = tmp_path / "run"
    fjfsim("+scene=impact", "scene.impact_speed_m_s=3.0", "+extension=[speed_restitution,kinetic_friction]",
           "extension.speed_restitution.speed_exponent=0.3", "output.rerun=false", f"hydra.run.dir={out}", cwd=tmp_path)
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["extension"]["speed_restitution"]["speed_exponent"] == 0.3
    assert results["config"]["extension"]["kinetic_friction"]["kinetic_ratio"] == 0.7  # the shipped default
    assert results["restitution_measured"] == pytest.approx(restitution_reference(FJF_STEEL["restitution"], 0.3, 1.0, 3.0),
                                                            rel=0.025)
    bad = fjfsim("+scene=impact", "+extension=cohesion", "extension.cohesion.energy_density=-5", f"hydra.run.dir={out}2",
                 cwd=tmp_path, check=False)
    assert bad.returncode == 2 and "extension.cohesion.energy_density = -5 is outside the allowed range" in bad.stderr


THIRD_PARTY_EXTENSION = '''
import warp as wp
from fjfsim.contact import SubModel
from fjfsim.extensions import Extension, ExtensionParameter

@wp.func
def doubled_restitution_damping(params: wp.array2d(dtype=float), pair: int, damping_ratio: float,
                                impact_speed: float) -> float:
    return damping_ratio * params[pair, 0]

class DampingScale(Extension):
    slot = "restitution"
    sub_model = SubModel("scaled_damping", doubled_restitution_damping, n_params=1)
    parameters = (ExtensionParameter("factor", "-", neutral=1.0, default=2.0, low=0.0, high=10.0),)

    def pack(self, values, pair):
        return (values["factor"],)
'''


def test_third_party_extension_plugin_is_used_without_editing_fjfsim(tmp_path):
    """A package outside the repository adds a restitution sub-model through entry points only."""
    env = plugin_package(tmp_path / "site", "dampscale", THIRD_PARTY_EXTENSION, "fjfsim.extensions",
                         "damping_scale = dampscale:DampingScale",
                         ("extension", "damping_scale.yaml", "# @package extension.damping_scale\nfactor: 2.0\n"))
    out = tmp_path / "run"
    fjfsim("+scene=impact", "+extension=damping_scale", "output.rerun=false", f"hydra.run.dir={out}", cwd=tmp_path,
           env=env)
    e = json.loads((out / "results.json").read_text())["restitution_measured"]
    log_e = math.log(FJF_STEEL["restitution"])
    beta = 2.0 * log_e / math.sqrt(log_e**2 + math.pi**2)  # doubled damping ratio
    expected = math.exp(beta * math.pi / math.sqrt(1.0 - beta**2))  # e of the doubled -beta (paper Eq. 7 inverted)
    assert e < 0.2 and e == pytest.approx(expected, rel=0.01)


@pytest.mark.quick
def test_shipped_extension_configs_switch_on_the_declared_defaults():
    """configs/extension/<name>.yaml (what +extension=<name> sets) holds the same values as the class declares."""
    from fjfsim_extensions import configs

    folder = Path(configs.__file__).parent / "extension"
    for name in ("cohesion", "kinetic_friction", "epsd_rolling", "speed_restitution"):
        text = (folder / f"{name}.yaml").read_text()
        assert text.startswith(f"# @package extension.{name}\n"), name
        assert {k: float(v) for k, v in yaml.safe_load(text).items()} == load_extension(name).defaults, name


def test_epsd_rolling_spring_rocks_a_sphere_with_the_period_of_its_stiffness():
    """Undamped EPSD (eta_r = 0) below the plastic limit: a sphere rolled slightly on a plate rocks about its
    contact point, I_c theta'' = -k_r theta with I_c = 7/5 m R^2, so T = 2 pi sqrt(I_c / k_r), and keeps its
    amplitude (the spring stores, does not dissipate)."""
    compliance, radius = 2.0, 0.01
    materials = materials_from_config(material_with_extensions(
        MATERIAL, {"epsd_rolling": {"compliance": compliance, "damping_ratio": 0.0}}))
    b = ModelBuilder(materials)
    b.add_wall(Wall.from_trimesh("plate", plate(0.2, 0.2), "steel"))
    b.add_clump(shapes.sphere(radius), "fjf", (0.0, 0.0, radius - 1e-5))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11))
    sim.run(0.3)  # settle
    fjf, steel = (materials.materials[materials.index(name)] for name in ("fjf", "steel"))
    E = effective_young(fjf, steel)
    mass = float(model.body_masses()[0])
    weight = mass * G
    overlap = (weight / (4.0 / 3.0 * E * math.sqrt(radius))) ** (2.0 / 3.0)
    mu_r = FJF_STEEL["rolling_friction"]
    k_r = 2.0 * E * math.sqrt(radius * overlap) * mu_r**2 * radius**2 / compliance
    period = 2.0 * math.pi * math.sqrt(1.4 * mass * radius**2 / k_r)
    w0 = 0.5 * mu_r * radius * weight / k_r * 2.0 * math.pi / period  # amplitude: half the plastic limit
    w, L, v = (getattr(sim.state, f"body_{k}").numpy() for k in ("angular_velocity", "angular_momentum", "velocity"))
    w[0], L[0], v[0] = (0.0, w0, 0.0), (0.0, 0.4 * mass * radius**2 * w0, 0.0), (w0 * radius, 0.0, 0.0)
    for k, a in (("angular_velocity", w), ("angular_momentum", L), ("velocity", v)):
        getattr(sim.state, f"body_{k}").assign(a)
    t, wy = [], []
    for _ in range(int(2.5 * period / sim.dt)):
        sim.step()
        t.append(sim.time)
        wy.append(float(sim.body("angular_velocity")[0, 1]))
    t, wy = np.array(t), np.array(wy)
    i = np.flatnonzero(np.sign(wy[1:]) != np.sign(wy[:-1]))
    crossings = t[i] - wy[i] * (t[i + 1] - t[i]) / (wy[i + 1] - wy[i])
    assert len(crossings) >= 4
    assert 2.0 * np.mean(np.diff(crossings)) == pytest.approx(period, rel=0.02)
    assert np.abs(wy[len(wy) // 2:]).max() == pytest.approx(w0, rel=0.02)

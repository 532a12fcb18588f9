"""Synthetic "measured" data: the simulator with hidden changes to the base model, plus measurement noise.

Used by ``tools/make_demo_dataset.py`` (the shipped demonstration datasets), the tests and the
benchmark. A hidden change is an extension switched on (by name, at a value of its fitted parameter)
or a base parameter set to another value (by material path), or several of them. Each condition's
"true" value is the changed model's simulated response (the mean over ``replicates`` seeds of the
runner: give a stochastic scene's truth a runner with another ``base_seed`` than the diagnosis's, or the
diagnosis would be handed its own seeds' mean); ``n`` repeats are
drawn from N(true, sd^2) with a seeded generator and the file holds their sample mean and sample SD, as
a lab would report them. Nothing of the hidden change is written into the rows unless ``provenance``
says it (the tests withhold it).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from fjfsim.runs.material_paths import get_path
from fjfsim.runs.measured import Dataset, MeasuredCondition, scene_config
from fjfsim.shipped import shipped_config

from .candidates import Candidate, extension_candidate, parameter_candidate
from .simulations import ConditionRunner


@dataclass(frozen=True)
class ConditionTemplate:
    """A condition to "measure": scene, overrides, observable, the noise SD of one repeat (in the observable's
    units, or as a fraction of the true value if ``relative``) and repeats."""

    name: str
    scene: str
    observable: str
    sd: float
    n: int = 5
    conditions: dict = field(default_factory=dict)
    relative: bool = False


DEMO_CONDITIONS: tuple[ConditionTemplate, ...] = (
    *(ConditionTemplate(f"impact_{v:g}m_s", "impact", "restitution_measured", 0.02, 10,
                        {"target": "wall", "impact_speed_m_s": v}) for v in (0.1, 0.3, 1.0, 2.0, 4.0)),
    *(ConditionTemplate(f"incline_{a}deg", "incline", "acceleration_m_s2", 0.10, 10,
                        {"incline_deg": float(a), "duration_s": 0.5}) for a in (20, 25, 30)),
    *(ConditionTemplate(f"roll_from_rest_{a:g}deg", "roll", "distance_m", 0.003, 10,
                        {"incline_deg": float(a), "initial_speed_m_s": 0.0, "duration_s": 0.6}) for a in (3.0, 4.5)),
    ConditionTemplate("roll_level_0.5m_s", "roll", "distance_m", 0.015, 10,
                      {"incline_deg": 0.0, "initial_speed_m_s": 0.5, "duration_s": 2.0}),
)
"""Cheap single-particle conditions where the four built-in extensions leave different fingerprints:
impacts at 0.1-4 m/s on steel (cohesion damps slow rebounds; speed-dependent restitution lowers e
above its 1 m/s reference speed), a sliding flat clump on a 20-30 deg steel incline (kinetic friction
speeds it up, cohesion slows it), a sphere rolling from rest on a 3 and 4.5 deg incline and rolling
out on the level from 0.5 m/s (EPSD rolling resistance lets it start faster and stop sooner; cohesion
slows both). About 3 s of simulation in all (2 CPU cores)."""

BENCH_CONDITIONS: tuple[ConditionTemplate, ...] = tuple(replace(t, n=8) for t in DEMO_CONDITIONS) + (
    ConditionTemplate("roll_level_1m_s", "roll", "distance_m", 0.03, 8,
                      {"incline_deg": 0.0, "initial_speed_m_s": 1.0, "duration_s": 3.0}),
)
"""The benchmark's 12 conditions of n = 8: the demonstration's, and a second level roll-out from 1 m/s."""

LEVEL_ROLLS: tuple[ConditionTemplate, ...] = tuple(
    ConditionTemplate(f"roll_level_{v:g}m_s", "roll", "distance_m", 0.02 * v / 0.5, 8,
                      {"incline_deg": 0.0, "initial_speed_m_s": v, "duration_s": 3.0}) for v in (0.3, 0.6, 0.9))
"""Three level roll-outs: cohesion and rolling resistance both shorten them alike (an ambiguity case)."""


FDR_CONDITIONS: tuple[ConditionTemplate, ...] = (
    *(ConditionTemplate(f"impact_{v:g}m_s", "impact", "restitution_measured", 0.02, 8,
                        {"target": "wall", "impact_speed_m_s": v}) for v in (0.15, 0.5, 1.5, 3.5)),
    *(ConditionTemplate(f"incline_{a}deg", "incline", "acceleration_m_s2", 0.08, 8,
                        {"incline_deg": float(a), "duration_s": 0.5}) for a in (22, 27, 33)),
    *(ConditionTemplate(f"roll_from_rest_{a:g}deg", "roll", "distance_m", 0.004, 8,
                        {"incline_deg": float(a), "initial_speed_m_s": 0.0, "duration_s": 0.6}) for a in (2.5, 4.0, 6.0)),
    ConditionTemplate("roll_level_0.7m_s", "roll", "distance_m", 0.02, 8,
                      {"incline_deg": 0.0, "initial_speed_m_s": 0.7, "duration_s": 2.0}),
)
"""The false-discovery benchmark's 11 conditions of n = 8 (speeds, inclines and SDs no test uses)."""


SMALL_HEAP = {"n_particles": 300, "cylinder_inner_diameter_m": 0.16, "cylinder_height_m": 0.6, "disc_diameter_m": 0.3}
"""A small real repose heap at the paper's lift speed: the calibration benchmark's (300 fruit, 160 mm cylinder,
300 mm disc) instead of the paper's 2000 fruit in a 250 mm cylinder on a 450 mm disc."""
SMALL_GROOVE = {"n_particles": 100, "chute_length_m": 0.6, "reservoir_length_m": 0.2}
"""A small guide-groove batch: 100 fruit (~0.6 kg) behind the gate of a 0.6 m chute instead of 300 on 1 m."""

BULK_CONDITIONS: tuple[ConditionTemplate, ...] = (
    ConditionTemplate("repose_angle", "repose", "angle_of_repose_deg", 1.5, 3, dict(SMALL_HEAP)),
    ConditionTemplate("repose_height", "repose", "heap_height_m", 0.05, 3, dict(SMALL_HEAP), relative=True),
    *(ConditionTemplate(f"groove_{a}deg", "groove", "mass_flow_rate_kg_s", 0.05, 3,
                        {**SMALL_GROOVE, "incline_deg": float(a)}, relative=True) for a in (15, 25, 35)),
)
"""The bulk tests labs run, on the small variants: a repose heap (angle, and its height from the same runs;
SD 1.5 deg and 5 %, n = 3) and the guide-groove flow rate at 15, 25 and 35 deg (SD 5 %, n = 3)."""


LAB_HEAP = {**SMALL_HEAP, "n_particles": 400}
"""A lab's heap: 400 fruit in the small heap's 160 mm cylinder on its 300 mm disc (ASSUMPTION: the size a lab
with a hand-filled cylinder would test; not from the paper)."""

LAB_BULK_CONDITIONS: tuple[ConditionTemplate, ...] = (
    ConditionTemplate("repose_angle", "repose", "angle_of_repose_deg", 1.5, 3, dict(LAB_HEAP)),
    ConditionTemplate("repose_height", "repose", "heap_height_m", 0.05, 3, dict(LAB_HEAP), relative=True),
    *(ConditionTemplate(f"groove_{a}deg", "groove", "mass_flow_rate_kg_s", 0.05, 3, {"incline_deg": float(a)},
                        relative=True) for a in (15, 20, 25, 30, 35)),
)
"""The bulk tests at the sizes a lab would send: a 400-fruit heap (angle and height; SD 1.5 deg and 5 %, n = 3)
and the guide groove with its default 300-fruit batch on its 1 m chute at 15, 20, 25, 30 and 35 deg (SD 5 %,
n = 3): what issue 21's lab-size dataset holds. Diagnosed with the cheap twins of :data:`CHEAP_TWINS`
corrected by runs at these sizes (:mod:`.fidelity`)."""


def shipped_material(name: str = "paper_calibrated") -> dict:
    """A shipped material config (configs/material/<name>.yaml) read as Hydra reads it."""
    return shipped_config(f"material/{name}")


def hidden_model(hidden: Mapping[str, float], base_material: Mapping) -> tuple[tuple[Candidate, ...], list[float]]:
    """The candidates and values of hidden changes ``{extension name or material path: value}``."""
    from fjfsim.extensions import available_extensions

    model, values = [], []
    for name, value in hidden.items():
        if name in available_extensions():
            model.append(extension_candidate(name))
        else:
            base = get_path(base_material, name)
            lo, hi = min(base, float(value)), max(base, float(value))
            model.append(parameter_candidate(name, lo - 1e-9 * max(abs(lo), 1), hi + 1e-9 * max(abs(hi), 1),
                                             base_material))
        values.append(float(value))
    return tuple(model), values


def synthetic_dataset(runner: ConditionRunner, templates=DEMO_CONDITIONS, hidden: Mapping[str, float] | None = None,
                      *, noise_seed: int = 0, replicates: int = 1, name: str = "synthetic", provenance: str = "synthetic: simulated, with measurement noise",
                      description: str = "", seed_per_repeat: bool = False) -> Dataset:
    """A dataset simulated with the hidden changes ``hidden`` (None or {}: the base model) at ``templates``,
    with seeded Gaussian measurement noise. ``seed_per_repeat``: each of a condition's n repeats is its own
    simulation (seeds ``base_seed`` ... + n - 1 of the runner) plus its noise, as a lab tests n heaps: the sample
    SD then holds the seed-to-seed scatter too (otherwise every repeat is the ``replicates``-seed mean plus noise,
    and that mean's own seed error is in no stated SD)."""
    rng = np.random.default_rng(noise_seed)
    model, values = hidden_model(hidden or {}, runner.base_material)
    rows = []
    for t in templates:
        params = {**scene_config(t.scene), **t.conditions}
        run = runner.responses(model or None, [values], t.scene, params, t.observable,
                               t.n if seed_per_repeat else replicates)["responses"][0]
        if not np.isfinite(run).any():
            raise RuntimeError(f"synthetic data: every simulation of {t.name} failed")
        truth = float(np.nanmean(run))
        noise = t.sd * abs(truth) if t.relative else t.sd
        if seed_per_repeat:
            if not np.isfinite(run).all():
                raise RuntimeError(f"synthetic data: a simulation of {t.name} failed (each repeat needs its own)")
            draws = run + rng.normal(0.0, noise, t.n)
        else:
            draws = truth + rng.normal(0.0, noise, t.n)
        sd = float(np.std(draws, ddof=1)) if t.n >= 2 else float(noise)
        rows.append(MeasuredCondition(t.name, t.scene, t.observable, float(draws.mean()), sd, int(t.n),
                                      dict(t.conditions), provenance))
    return Dataset(tuple(rows), name=name, synthetic=True, provenance=provenance, description=description)

"""Synthetic "measured" data: the simulator with one hidden extension switched on, plus measurement noise.

Used by ``tools/make_demo_dataset.py`` (the shipped demonstration dataset), the tests and the benchmark.
Each condition's "true" value is the hidden model's simulated response; ``n`` repeats are drawn
from N(true, sd^2) with a seeded generator and the file holds their sample mean and sample SD,
as a lab would report them. Nothing of the hidden effect is written into the rows unless
``provenance`` says it (the tests withhold it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fjfsim.extensions import load_extension

from .candidates import Candidate
from fjfsim.measured import Dataset, MeasuredCondition, scene_config
from .simulations import ConditionRunner


@dataclass(frozen=True)
class ConditionTemplate:
    """A condition to "measure": scene, overrides, observable, the noise SD of one repeat and repeats."""

    name: str
    scene: str
    observable: str
    sd: float
    n: int = 5
    conditions: dict = field(default_factory=dict)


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


def shipped_material(name: str = "paper_calibrated") -> dict:
    """A shipped material config (configs/material/<name>.yaml) read as Hydra reads it (OmegaConf: ``4.65e5``
    is a number; ``yaml.safe_load`` would read it as a string and the result store key would differ)."""
    from importlib.resources import files
    from pathlib import Path

    from omegaconf import OmegaConf

    try:
        folder = files("fjfsim.configs")
    except ModuleNotFoundError:  # run from a checkout, whose fjfsim/ has no configs/ (mapped in at install)
        folder = Path(__file__).resolve().parents[2] / "configs"
    text = (folder / "material" / f"{name}.yaml").read_text()
    return OmegaConf.to_container(OmegaConf.create(text), resolve=True)


def hidden_candidate(extension: str, parameter: str | None = None) -> Candidate:
    ext = load_extension(extension)
    fitted = [p for p in ext.parameters if p.fitted] if parameter is None else [ext.parameter(parameter)]
    return Candidate(ext, fitted[0])


def synthetic_dataset(runner: ConditionRunner, templates=DEMO_CONDITIONS, hidden: tuple[str, float] | None = None,
                      *, noise_seed: int = 0, replicates: int = 1, name: str = "synthetic",
                      provenance: str = "synthetic: simulated, with measurement noise", description: str = "") -> Dataset:
    """A dataset simulated with ``hidden = (extension, value of its fitted parameter)`` (None: the base
    model) at ``templates``, with seeded Gaussian measurement noise."""
    rng = np.random.default_rng(noise_seed)
    candidate = None if hidden is None else hidden_candidate(hidden[0])
    rows = []
    for t in templates:
        params = {**scene_config(t.scene), **t.conditions}
        values = None if candidate is None else [hidden[1]]
        run = runner.responses(candidate, values, t.scene, params, t.observable, replicates)["responses"][0]
        if not np.isfinite(run).any():
            raise RuntimeError(f"synthetic data: every simulation of {t.name} failed")
        truth = float(np.nanmean(run))
        draws = truth + rng.normal(0.0, t.sd, t.n)
        sd = float(np.std(draws, ddof=1)) if t.n >= 2 else float(t.sd)
        rows.append(MeasuredCondition(t.name, t.scene, t.observable, float(draws.mean()), sd, int(t.n),
                                      dict(t.conditions), provenance))
    return Dataset(tuple(rows), name=name, synthetic=True, provenance=provenance, description=description)

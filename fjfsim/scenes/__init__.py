"""Scene plugins: what a run builds, drives, decides and measures.

A scene is a subclass of :class:`Scene` registered under the entry-point group
``fjfsim.scenes`` (``name = "package.module:Class"``); its Hydra config
``scene/<name>.yaml`` lives in a config module registered under
``fjfsim.configs``.  Built-in scenes (``plugins/fjfsim_scenes``) use exactly
that mechanism, so a third-party package adds a scene without touching fjfsim.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np

from ..materials import MaterialTable
from ..model import Model, ModelBuilder
from ..simulation import Simulation, time_step
from ..solver import Solver

SCENE_GROUP = "fjfsim.scenes"
CONFIG_GROUP = "fjfsim.configs"


@dataclass
class RunContext:
    """What the framework hands a scene: materials, numerics, randomness and outputs."""

    materials: MaterialTable
    rayleigh_fraction: float = 0.22
    seed: int = 0
    device: str = "cpu"
    output_dir: Path = field(default_factory=Path.cwd)
    recorder: object = None  # fjfsim.io.recording.Recorder; None -> nothing recorded
    progress: object = None  # callable(sim_time_s, fraction_done) or None
    max_speed_m_s: float = 50.0
    solver_options: dict = field(default_factory=dict)

    @property
    def rng(self) -> np.random.Generator:
        """A generator seeded from ``seed`` (each call starts the same stream)."""
        return np.random.default_rng(self.seed)

    def make_simulation(self, builder: ModelBuilder, *, particle_material="fjf", gravity=(0.0, 0.0, -9.81),
                        min_radius=None, body_capacity=None, sphere_capacity=None,
                        rayleigh_fraction=None) -> Simulation:
        """Finalize ``builder`` on the context's device and wrap it with a solver.

        dt = rayleigh_fraction x Rayleigh step of ``particle_material`` at the smallest
        sphere radius (``min_radius`` when bodies are inserted later).
        """
        model: Model = builder.finalize(self.device, body_capacity=body_capacity, sphere_capacity=sphere_capacity)
        fraction = self.rayleigh_fraction if rayleigh_fraction is None else rayleigh_fraction
        dt = time_step(model, fraction, materials=[particle_material], min_radius=min_radius)
        solver = Solver(model, dt, gravity=gravity, **self.solver_options)
        return Simulation(model, solver, max_speed=self.max_speed_m_s)


@dataclass
class SceneResult:
    """A scene's outcome: its measurement (JSON-able), whether it ran to completion, and the final simulation."""

    measurement: dict
    simulation: Simulation | None = None
    complete: bool = True
    error: str | None = None


class Scene(ABC):
    """Base class of scenes.  ``params`` is the scene's config section (plain dict)."""

    name: str = "scene"

    def __init__(self, params: dict, context: RunContext):
        self.params = dict(params)
        self.context = context
        self.validate()

    def validate(self) -> None:
        """Raise ValueError for bad parameters before anything is simulated."""

    @abstractmethod
    def run(self) -> SceneResult:
        """Build, simulate and measure."""


def available_scenes() -> dict[str, object]:
    """Registered scene entry points by name."""
    return {ep.name: ep for ep in entry_points(group=SCENE_GROUP)}


def load_scene(name: str) -> type[Scene]:
    """The Scene class registered as ``name``; unknown names list the choices."""
    eps = available_scenes()
    if name not in eps:
        raise KeyError(f"unknown scene {name!r}; registered scenes: {sorted(eps)}")
    cls = eps[name].load()
    if not (isinstance(cls, type) and issubclass(cls, Scene)):
        raise TypeError(f"entry point {name!r} = {eps[name].value} is not a fjfsim Scene subclass")
    return cls

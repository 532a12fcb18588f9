"""Scene plugins: what a run builds, drives, decides and measures.

A scene is a subclass of :class:`Scene` registered under the entry-point group
``fjfsim.scenes`` (``name = "package.module:Class"``); its Hydra config
``scene/<name>.yaml`` lives in a config module registered under
``fjfsim.configs``.  Built-in scenes (``plugins/fjfsim_scenes``) use exactly
that mechanism, so a third-party package adds a scene without touching fjfsim.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import lru_cache
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np

from ..materials import MaterialTable
from ..model import Model, ModelBuilder
from ..simulation import DEFAULT_RAYLEIGH_FRACTION, Simulation, time_step
from ..solver import Solver

SCENE_GROUP = "fjfsim.scenes"  # configs: group "fjfsim.configs", read by the Hydra search-path plugin


@dataclass
class RunContext:
    """What the framework hands a scene: materials, numerics, randomness and outputs."""

    materials: MaterialTable
    rayleigh_fraction: float = DEFAULT_RAYLEIGH_FRACTION
    seed: int = 0
    device: str = "cpu"
    output_dir: Path = field(default_factory=Path.cwd)
    recorder: object = None  # fjfsim.io.recording.Recorder; None -> nothing recorded
    progress: object = None  # callable(sim_time_s, fraction_done) or None
    max_speed_m_s: float = 50.0
    log_interval_s: float = 0.05  # simulated seconds between recorded frames
    solver_options: dict = field(default_factory=dict)
    simulation: Simulation | None = None  # the last simulation made (kept for interrupted runs)
    _last_frame: float = -math.inf
    _meshes_logged: bool = False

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
        options = dict(self.solver_options)
        skin_fraction = options.pop("skin_fraction", None)
        if skin_fraction is not None and model.max_radius > 0:
            options["skin"] = float(skin_fraction) * model.max_radius
        solver = Solver(model, dt, gravity=gravity, **options)
        self.simulation = Simulation(model, solver, max_speed=self.max_speed_m_s)
        self._last_frame, self._meshes_logged = -math.inf, False
        return self.simulation

    def record(self, sim: Simulation, force: bool = False, fraction_done: float | None = None):
        """Log a frame (particles, wall poses, kinetic energy, particle count) every ``log_interval_s``; report progress."""
        if self.progress is not None:
            self.progress(sim, fraction_done)
        rec = self.recorder
        if rec is None or (not force and sim.time - self._last_frame < self.log_interval_s - 1e-12):
            return
        self._last_frame = sim.time
        m = sim.model
        if not self._meshes_logged:
            for w in m.walls:
                rec.log_static_mesh(w.name, w.vertices, w.faces)
            self._meshes_logged = True
        if m.walls:
            pos, rot = m.wall_arrays.position.numpy(), m.wall_arrays.orientation.numpy()
            for k, w in enumerate(m.walls):
                rec.log_mesh_pose(w.name, sim.time, pos[k], rot[k])
        x, r, sphere_body = sim.active_spheres()
        speed = np.linalg.norm(sim.body("velocity"), axis=1)[sphere_body] if m.n_bodies else np.zeros(0)
        rec.log_particles(sim.time, x, r, sphere_body, speed)
        rec.log_scalar("kinetic_energy", sim.time, sim.kinetic_energy())
        rec.log_scalar("particle_count", sim.time, float(m.active_mask().sum()))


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
    observables: dict[str, str] = {}
    """Numeric results keys a measurement may compare with, and their units (``{"angle_of_repose_deg": "deg"}``)."""
    conditions: dict[str, tuple[float, float]] = {}
    """Condition variables a lab varies in this test and their practical range (SI, within what ``validate``
    allows), e.g. ``{"incline_deg": (15.0, 35.0)}``: where a diagnosis looks for a measurement that would
    tell two explanations apart."""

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


def scene_config(name: str) -> dict:
    """The shipped config ``scene/<name>.yaml`` of a scene (the defaults a run starts from), without its
    ``name``, from the config modules registered under ``fjfsim.configs``; KeyError if none has it.
    Read with OmegaConf, as Hydra reads it (``4.65e5`` is a number, not a string); read once per process
    (a fresh copy each call)."""
    return copy.deepcopy(_read_scene_config(name))


@lru_cache(maxsize=None)
def _read_scene_config(name: str) -> dict:
    from importlib.resources import files

    from omegaconf import OmegaConf

    for ep in sorted(entry_points(group="fjfsim.configs"), key=lambda e: e.name):
        try:
            path = files(ep.value) / "scene" / f"{name}.yaml"
        except ModuleNotFoundError:
            continue
        if path.is_file():
            values = OmegaConf.to_container(OmegaConf.create(path.read_text())) or {}
            values.pop("name", None)
            return values
    raise KeyError(f"scene {name!r} has no config scene/{name}.yaml in any registered config module")


def load_scene(name: str) -> type[Scene]:
    """The Scene class registered as ``name``; unknown names list the choices."""
    eps = available_scenes()
    if name not in eps:
        raise KeyError(f"unknown scene {name!r}; registered scenes: {sorted(eps)}")
    cls = eps[name].load()
    if not (isinstance(cls, type) and issubclass(cls, Scene)):
        raise TypeError(f"entry point {name!r} = {eps[name].value} is not a fjfsim Scene subclass")
    return cls

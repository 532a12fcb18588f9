"""A running simulation: model + solver + clock, with blow-up checks and energy bookkeeping."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .materials import check_range, rayleigh_time_step
from .model import Model
from .solver import Solver

MAX_STABLE_RAYLEIGH_FRACTION = 0.5
# Default fraction of the Rayleigh step, chosen from evidence (tools/timestep_study.py; README "Time step").
DEFAULT_RAYLEIGH_FRACTION = 0.11


class SimulationBlowUp(RuntimeError):
    """The state became non-finite or a particle ran away; the last valid state was restored."""

    def __init__(self, message, step, time, body):
        super().__init__(message)
        self.step, self.time, self.body = step, time, body


def validate_rayleigh_fraction(rayleigh_fraction) -> float:
    """The time-step fraction, checked to lie in (0, 0.5]."""
    return check_range("timestep.rayleigh_fraction", rayleigh_fraction, 0.0, MAX_STABLE_RAYLEIGH_FRACTION, low_open=True)


def time_step(model: Model, rayleigh_fraction: float, materials=None, min_radius: float | None = None) -> float:
    """dt = fraction x min over particle materials of the Rayleigh time step of the smallest sphere element [s].

    ``min_radius`` overrides the smallest radius (a factory knows its smallest
    possible sphere before inserting any).  The fraction must lie in (0, 0.5].
    """
    f = validate_rayleigh_fraction(rayleigh_fraction)
    r = min_radius if min_radius is not None else model.min_radius
    if not (r > 0 and math.isfinite(r)):
        raise ValueError("cannot size the time step: the model has no sphere yet and no min_radius was given")
    names = materials or sorted({model.materials.materials[i].name for i in _particle_materials(model)})
    return f * min(rayleigh_time_step(model.materials.materials[model.materials.index(n)], r) for n in names)


def _particle_materials(model: Model):
    if model.n_bodies == 0:
        return range(len(model.materials))
    return np.unique(model.bodies.material.numpy()[: model.n_bodies])


@dataclass
class Snapshot:
    arrays: dict
    time: float
    steps: int


class Simulation:
    """Steps a model in time and guards against blow-ups.

    ``domain`` = (lower, upper) corners [m]: bodies whose centre leaves it are
    removed at each check (a fruit falling off the disc edge).

    Every ``check_interval`` steps the state is checked: a non-finite value or
    a particle faster than ``max_speed`` [m/s] stops the run with
    :class:`SimulationBlowUp` (naming step, time and particle) after restoring
    the last state that passed the check, so nothing invalid is ever reported.
    """

    STATE_FIELDS = ("position", "orientation", "velocity", "angular_velocity", "angular_momentum", "velocity_change", "angular_velocity_change", "active")

    def __init__(self, model: Model, solver: Solver, max_speed: float = 50.0, check_interval: int = 200,
                 domain=None):
        self.model = model
        self.domain = None if domain is None else (np.asarray(domain[0], float), np.asarray(domain[1], float))
        self.removed = 0  # bodies that left the domain
        self.solver = solver
        self.max_speed = check_range("max_speed_m_s", max_speed, 0.0, low_open=True)
        self.check_interval = int(check_interval)
        self.time = 0.0
        self.steps = 0
        self.sphere_steps = 0  # sum over steps of the sphere elements in use (throughput accounting)
        self._last_good = self.snapshot()

    @property
    def dt(self) -> float:
        return self.solver.dt

    # -- state access ----------------------------------------------------------
    def body(self, name: str) -> np.ndarray:
        """A body field for the slots in use, e.g. ``body("velocity")`` (n_bodies, 3)."""
        return getattr(self.model.bodies, name).numpy()[: self.model.n_bodies]

    def sphere_positions(self) -> np.ndarray:
        return self.model.spheres.position.numpy()[: self.model.n_spheres]

    def active_spheres(self):
        """Positions [m] (M, 3), radii [m] (M,) and body indices (M,) of the sphere elements of active bodies."""
        m = self.model
        body = m.spheres.body.numpy()[: m.n_spheres]
        keep = m.active_mask()[body] if m.n_spheres else np.zeros(0, bool)
        return self.sphere_positions()[keep], m.spheres.radius.numpy()[: m.n_spheres][keep], body[keep]

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy of the active bodies [J]."""
        m = self.model
        active = m.active_mask()
        mass = m.body_masses()[active]
        v = self.body("velocity")[active].astype(float)
        w = self.body("angular_velocity")[active].astype(float)
        q = self.body("orientation")[active].astype(float)
        inertia = m.bodies.inertia.numpy()[: m.n_bodies][active].astype(float)
        wb = _rotate_inv(q, w)
        return float(0.5 * (mass * (v * v).sum(1)).sum() + 0.5 * (inertia * wb * wb).sum())

    def angular_momentum(self) -> np.ndarray:
        """Total angular momentum about the origin, sum of I_w omega + m x cross v [kg m^2/s]."""
        m = self.model
        active = m.active_mask()
        q = self.body("orientation")[active].astype(float)
        w = self.body("angular_velocity")[active].astype(float)
        inertia = m.bodies.inertia.numpy()[: m.n_bodies][active].astype(float)
        spin = _rotate(q, inertia * _rotate_inv(q, w))
        x, v = self.body("position")[active].astype(float), self.body("velocity")[active].astype(float)
        orbital = m.body_masses()[active, None] * np.cross(x, v)
        return (spin + orbital).sum(0)

    # -- time stepping ----------------------------------------------------------
    def snapshot(self) -> Snapshot:
        b = self.model.bodies
        return Snapshot({k: getattr(b, k).numpy().copy() for k in self.STATE_FIELDS}, self.time, self.steps)

    def restore(self, snap: Snapshot):
        b = self.model.bodies
        for k, v in snap.arrays.items():
            getattr(b, k).assign(v)
        self.time, self.steps = snap.time, snap.steps
        self.solver.mark_dirty()

    def check(self):
        """Raise :class:`SimulationBlowUp` if the state is non-finite or a particle outruns ``max_speed``."""
        m = self.model
        n = m.n_bodies
        if n == 0:
            return
        active = m.active_mask()
        x = self.body("position")
        v = self.body("velocity")
        w = self.body("angular_velocity")
        bad = active & ~(np.isfinite(x).all(1) & np.isfinite(v).all(1) & np.isfinite(w).all(1))
        speed = np.where(active, np.linalg.norm(np.nan_to_num(v, nan=np.inf), axis=1), 0.0)
        spin_speed = np.where(active, np.linalg.norm(np.nan_to_num(w, nan=np.inf), axis=1) * m.max_radius, 0.0)
        fast = active & ((speed > self.max_speed) | (spin_speed > self.max_speed))
        if bad.any() or fast.any():
            body = int(np.flatnonzero(bad | fast)[0])
            what = "non-finite state" if bad[body] else f"speed {max(speed[body], spin_speed[body]):.3g} m/s > max_speed_m_s = {self.max_speed:g}"
            step, time = self.steps, self.time
            self.restore(self._last_good)
            raise SimulationBlowUp(
                f"simulation blew up at step {step} (t = {time:.6g} s): particle {body} has {what}; "
                f"restored the last valid state (t = {self.time:.6g} s). Reduce timestep.rayleigh_fraction.",
                step,
                time,
                body,
            )
        self._last_good = self.snapshot()
        if self.domain is not None:
            self.remove_outside(*self.domain)

    def remove_outside(self, lower, upper) -> int:
        """Remove the active bodies whose centre of mass lies outside the box [lower, upper]; returns how many."""
        x = self.body("position")
        outside = self.model.active_mask() & ~np.all((x >= lower) & (x <= upper), axis=1)
        idx = np.flatnonzero(outside)
        if idx.size:
            self.model.remove_bodies(idx)
            self.solver.mark_dirty()
            self.removed += int(idx.size)
        return int(idx.size)

    def step(self, n: int = 1):
        for _ in range(int(n)):
            self.solver.step()
            self.steps += 1
            self.sphere_steps += self.model.n_spheres
            self.time += self.solver.dt
            if self.steps % self.check_interval == 0:
                self.check()

    def run(self, duration: float, callback=None, every: int | None = None):
        """Advance by ``duration`` [s]; ``callback(sim)`` is called every ``every`` steps."""
        n = int(round(duration / self.solver.dt))
        for k in range(n):
            self.step()
            if callback is not None and every and (k + 1) % every == 0:
                callback(self)


def _rotate(q, v):
    u, w = q[:, :3], q[:, 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _rotate_inv(q, v):
    qc = q.copy()
    qc[:, :3] *= -1.0
    return _rotate(qc, v)

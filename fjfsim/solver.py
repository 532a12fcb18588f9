"""The explicit DEM solver: ``solver.step(state_in, state_out, control, contacts, dt)``.

One step is three launches (:mod:`fjfsim.kernels`): the contact forces of every body (reading
``state_in`` and the contacts' histories, writing the histories), the leapfrog integration into
``state_out`` (with the spheres' new centres), and the walls' prescribed motion. The solver owns only
scratch: force accumulators, the per-step wall hits and parallel-contact groups, and the diagnostics
(running maxima of the overlap and the speed, a non-finite flag) that :class:`fjfsim.simulation.Simulation`
checks. Launches are recorded once per combination of arrays (``wp.Launch``), or captured as a CUDA graph.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import kernels as K
from .contacts import Contacts
from .model import Control, Model, State


class Solver:
    """Steps a :class:`Model`'s states with gravity [m/s^2]; ``max_wall_contacts`` per sphere at once;
    ``parallel_contact_damping=False`` drops the parallel-contact share (as codes without it), ``deterministic``
    makes the force summation order fixed on a GPU too (:mod:`fjfsim.kernels`)."""

    def __init__(self, model: Model, gravity=(0.0, 0.0, -9.81), max_wall_contacts: int = 4,
                 parallel_contact_damping: bool = True, deterministic: bool = False):
        self.model = model
        self.parallel_contact_damping = bool(parallel_contact_damping)
        self.deterministic = bool(deterministic)
        self.device = model.device
        self.gravity = np.asarray(gravity, dtype=float)
        if self.gravity.shape != (3,) or not np.isfinite(self.gravity).all():
            raise ValueError(f"gravity must be three finite numbers [m/s^2], got {gravity!r}")
        self.max_wall_contacts = int(max_wall_contacts)
        d, nb, ns = self.device, model._nb, model._ns
        mw = self.max_wall_contacts
        hist_t = model.contact_law.history_type
        self.body_force = wp.zeros(nb, dtype=wp.vec3, device=d)  # accumulated contact force [N]
        self.body_torque = wp.zeros(nb, dtype=wp.vec3, device=d)  # accumulated contact torque [N m]
        self.body_resistance = wp.zeros(nb, dtype=float, device=d)  # rolling resistance against the spin [N m]
        self.hit_wall = wp.zeros((ns, mw), dtype=int, device=d)
        self.hit_normal = wp.zeros((ns, mw), dtype=wp.vec3, device=d)
        self.hit_overlap = wp.zeros((ns, mw), dtype=float, device=d)
        self.hit_history = wp.zeros((ns, mw), dtype=hist_t, device=d)
        self.hit_count = wp.zeros(ns, dtype=int, device=d)
        cap = K.GROUP_CAPACITY if model.multisphere else 1
        self.group_other = wp.zeros((nb, cap), dtype=int, device=d)
        self.group_stiffness = wp.zeros((nb, cap), dtype=float, device=d)
        self.group_normal = wp.zeros((nb, cap), dtype=wp.vec3, device=d)
        self.diagnostics = wp.zeros(K.N_DIAGNOSTICS, dtype=float, device=d)
        self._launches: dict = {}

    def contacts(self, **options) -> Contacts:
        """Contacts for this solver's model (``options``: see :class:`Contacts`)."""
        return Contacts(self.model, max_wall_contacts=self.max_wall_contacts, **options)

    def _params(self, dt: float, wall_speed: float = 0.0) -> K.StepParameters:
        p = K.StepParameters()
        p.dt = float(dt)
        p.gravity = wp.vec3(*self.gravity)
        p.max_wall_contacts = self.max_wall_contacts
        p.wall_speed = float(wall_speed)
        return p

    def _record(self, state_in: State, state_out: State, control: Control, contacts: Contacts, dt: float):
        m, d = self.model, self.device
        multisphere = m.multisphere and self.parallel_contact_damping
        if multisphere and self.group_other.shape[1] < K.GROUP_CAPACITY:
            nb = m._nb
            self.group_other = wp.zeros((nb, K.GROUP_CAPACITY), dtype=int, device=d)
            self.group_stiffness = wp.zeros((nb, K.GROUP_CAPACITY), dtype=float, device=d)
            self.group_normal = wp.zeros((nb, K.GROUP_CAPACITY), dtype=wp.vec3, device=d)
        p = self._params(dt, control.wall_speed())
        nb, si, so, c = m.n_live, state_in, state_out, contacts
        rec = lambda kernel, dim, inputs: wp.launch(kernel, dim=dim, inputs=inputs, device=d, record_cmd=True)
        forces = rec(K.force_kernel(m.contact_law, multisphere, self.deterministic), nb, [
            p, m.pairs, m.body_mass, m.body_inertia, m.body_material, m.body_sphere_start, m.body_sphere_count,
            m.body_active, m.sphere_body, m.sphere_radius, m.triangle_v0, m.triangle_v1, m.triangle_v2, m.triangle_wall,
            m.wall_material,
            si.body_position, si.body_orientation, si.body_velocity, si.body_angular_velocity, si.body_velocity_change,
            si.body_angular_velocity_change, si.sphere_position, si.wall_position, si.wall_orientation,
            si.max_point_speed,
            control.wall_velocity, control.wall_angular_velocity,
            c.pair_index, c.pair_count, c.pair_history, c.wall_candidate, c.wall_candidate_count, c.wall_slot_wall,
            c.wall_slot_normal, c.wall_slot_history, c.wall_slot_count,
            self.hit_wall, self.hit_normal, self.hit_overlap, self.hit_history, self.hit_count, self.group_other,
            self.group_stiffness, self.group_normal,
            self.body_force, self.body_torque, self.body_resistance, so.max_point_speed, self.diagnostics])
        integrate = rec(K.integrate_bodies, nb, [
            p, m.body_mass, m.body_inertia, m.body_active, m.body_sphere_start, m.body_sphere_count, m.body_reach,
            m.sphere_offset,
            si.body_position, si.body_orientation, si.body_velocity, si.body_angular_velocity,
            si.body_angular_momentum,
            c.position_at_build, c.max_displacement_sq,
            self.body_force, self.body_torque, self.body_resistance,
            so.body_position, so.body_orientation, so.body_velocity, so.body_angular_velocity,
            so.body_angular_momentum, so.body_velocity_change, so.body_angular_velocity_change, so.sphere_position,
            so.max_point_speed, self.diagnostics])
        launches = [forces, integrate]
        if m.walls:
            launches.append(rec(K.integrate_walls, len(m.walls), [
                p, si.wall_position, si.wall_orientation, control.wall_velocity, control.wall_angular_velocity,
                so.wall_position, so.wall_orientation]))
        return launches

    def step(self, state_in: State, state_out: State, control: Control, contacts: Contacts, dt: float) -> None:
        """Advance ``state_in`` by ``dt`` [s] into ``state_out`` (the contacts must be valid: see
        :func:`fjfsim.contacts.collide`)."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"time step dt = {dt!r} s must be positive")
        m = self.model
        if m.n_live == 0:
            state_out.assign(state_in)
            return
        key = (id(state_in), id(state_out), id(control), id(contacts.pair_index), id(contacts.wall_candidate),
               m.n_live, m.multisphere, control.version, float(dt))
        launches = self._launches.get(key)
        if launches is None:
            if len(self._launches) > 16:
                self._launches.clear()
            launches = self._launches[key] = self._record(state_in, state_out, control, contacts, dt)
        for launch in launches:
            launch.launch()

    def read_diagnostics(self, reset: bool = True) -> dict:
        """Running maxima since the last reset: overlap / radius, speed [m/s], non-finite state, group overflows."""
        v = self.diagnostics.numpy().astype(float)
        if reset:
            self.diagnostics.zero_()
        return {"max_overlap_fraction": v[K.DIAG_OVERLAP], "nonfinite": bool(v[K.DIAG_NONFINITE] > 0),
                "max_speed_m_s": v[K.DIAG_SPEED], "group_overflows": int(v[K.DIAG_GROUP_OVERFLOW])}

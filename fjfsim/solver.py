"""The explicit DEM solver: ``solver.step(state_in, state_out, control, contacts, dt)``.

One step is two launches: the contact forces of every body (:mod:`fjfsim.kernels_forces`: reading ``state_in``
and the contacts' histories, writing the histories), and the leapfrog integration into ``state_out``
(:mod:`fjfsim.kernels_integration`: with the spheres' new centres and the walls' prescribed motion). The solver owns only
scratch: force accumulators, the per-step wall hits and parallel-contact groups, and the diagnostics
(running maxima of the overlap and the speed, a non-finite flag) that :class:`fjfsim.simulation.Simulation`
checks. Launches are recorded once per combination of arrays (``wp.Launch``); a change of the live slots (bodies
inserted) only sets the recorded launches' dimension.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import kernels_forces as F
from . import kernels_integration as I
from .contacts import Contacts
from .model import Control, Model, State


DAMPING_RATE_LIMIT = 1.0
"""Default largest dt (D_i + D_j) a contact's tangential dashpot may see (:func:`fjfsim.kernels_forces.damping_scale`)."""


class Solver:
    """Steps a :class:`Model`'s states with gravity [m/s^2]; ``max_wall_contacts`` per sphere at once;
    ``parallel_contact_damping=False`` drops the parallel-contact share (as codes without it), ``deterministic``
    makes the force summation order fixed on a GPU too (:mod:`fjfsim.kernels_forces`); ``damping_rate_limit`` L
    caps dt (D_i + D_j) a contact's tangential dashpot sees (:func:`fjfsim.kernels_forces.damping_scale`)."""

    def __init__(self, model: Model, gravity=(0.0, 0.0, -9.81), max_wall_contacts: int = 4,
                 parallel_contact_damping: bool = True, deterministic: bool = False,
                 damping_rate_limit: float = DAMPING_RATE_LIMIT):
        self.model = model
        self.parallel_contact_damping = bool(parallel_contact_damping)
        self.deterministic = bool(deterministic)
        self.device = model.device
        self.gravity = np.asarray(gravity, dtype=float)
        if self.gravity.shape != (3,) or not np.isfinite(self.gravity).all():
            raise ValueError(f"gravity must be three finite numbers [m/s^2], got {gravity!r}")
        self.max_wall_contacts = int(max_wall_contacts)
        self.damping_rate_limit = float(damping_rate_limit)
        if not self.damping_rate_limit > 0.0:
            raise ValueError(f"damping_rate_limit must be positive (inf: no limit), got {damping_rate_limit!r}")
        d, nb = self.device, model.body_array_length
        self.loads = I.BodyLoads()  # what the force launch accumulates per body (kernels_integration.BodyLoads)
        self.loads.force = wp.zeros(nb, dtype=wp.vec3, device=d)
        self.loads.torque = wp.zeros(nb, dtype=wp.vec3, device=d)
        self.loads.resistance = wp.zeros(nb, dtype=float, device=d)
        self._allocate_hits()
        self.groups = F.contact_groups(self._group_rows(), F.GROUP_CAPACITY if model.multisphere else 1, d)
        self.diagnostics = wp.zeros(I.N_DIAGNOSTICS, dtype=float, device=d)
        self._launches: dict = {}

    def _hit_rows(self) -> int:
        """Rows of the per-step wall-hit scratch: one per sphere slot on a GPU; on the CPU one per sphere of the
        largest body (at least 8), reused by every body's thread in turn (:func:`fjfsim.kernels_forces.force_kernel`)."""
        if wp.get_device(self.device).is_cpu:
            return min(max(8, self.model.max_body_spheres), self.model.sphere_array_length)
        return self.model.sphere_array_length

    def _allocate_hits(self) -> None:
        d, rows, mw = self.device, self._hit_rows(), self.max_wall_contacts
        hist_t = self.model.contact_law.history_type
        self.hit_wall = wp.zeros((rows, mw), dtype=int, device=d)
        self.hit_normal = wp.zeros((rows, mw), dtype=wp.vec3, device=d)
        self.hit_overlap = wp.zeros((rows, mw), dtype=float, device=d)
        self.hit_history = wp.zeros((rows, mw), dtype=hist_t, device=d)
        self.hit_count = wp.zeros(rows, dtype=int, device=d)

    def _group_rows(self) -> int:
        """Rows of the parallel-contact group table: one per body slot on a GPU (threads at once); on the CPU, where
        Warp runs a launch's threads one after the other, one row that every body reuses (it stays in cache)."""
        return 1 if wp.get_device(self.device).is_cpu else self.model.body_array_length

    def contacts(self, **options) -> Contacts:
        """Contacts for this solver's model (``options``: see :class:`Contacts`)."""
        return Contacts(self.model, max_wall_contacts=self.max_wall_contacts, **options)

    def _params(self, dt: float, wall_speed: float = 0.0) -> I.StepParameters:
        p = I.StepParameters()
        p.dt = float(dt)
        p.gravity = wp.vec3(*self.gravity)
        p.max_wall_contacts = self.max_wall_contacts
        p.wall_speed = float(wall_speed)
        p.n_walls = len(self.model.walls)
        p.damping_rate_limit = min(self.damping_rate_limit, 1.0e30)
        return p

    def _dims(self) -> dict:
        """Launch dimension of each recorded launch: the live body slots (and, for the integration, the walls)."""
        m = self.model
        return {"forces": m.n_live, "integrate": max(m.n_live, len(m.walls))}

    def _record(self, state_in: State, state_out: State, control: Control, contacts: Contacts, dt: float):
        m, d = self.model, self.device
        multisphere = m.multisphere and self.parallel_contact_damping
        if multisphere and self.groups.other.shape[1] < F.GROUP_CAPACITY:
            self.groups = F.contact_groups(self._group_rows(), F.GROUP_CAPACITY, d)
        p = self._params(dt, control.wall_speed())
        si, so, c = state_in, state_out, contacts
        dims = self._dims()
        rec = lambda name, kernel, inputs: wp.launch(kernel, dim=max(dims[name], 1), inputs=inputs, device=d,
                                                     record_cmd=True)
        model, state_in, state_out = m.kernel_arrays(), si.kernel_arrays(), so.kernel_arrays()
        forces = rec("forces", F.force_kernel(m.contact_law, multisphere, self.deterministic), [
            p, m.pairs, model, state_in, control.wall_velocity, control.wall_angular_velocity,
            c.pair_list, c.wall_candidate, c.wall_candidate_count, c.wall_gap, c.position_at_build, c.wall_slots,
            c.moved,
            self.hit_wall, self.hit_normal, self.hit_overlap, self.hit_history, self.hit_count, self.groups,
            self.loads, state_out, self.diagnostics])
        integrate = rec("integrate", I.integrate_bodies, [
            p, model, state_in, control.wall_velocity, control.wall_angular_velocity, c.position_at_build,
            c.body_skin, c.moved, self.loads, state_out, self.diagnostics])
        return {"forces": forces, "integrate": integrate}, dims

    def step(self, state_in: State, state_out: State, control: Control, contacts: Contacts, dt: float) -> None:
        """Advance ``state_in`` by ``dt`` [s] into ``state_out`` (the contacts must be valid: see
        :func:`fjfsim.contacts.collide`)."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"time step dt = {dt!r} s must be positive")
        m = self.model
        if m.n_live == 0:
            state_out.assign(state_in)
            return
        if m.max_body_spheres > self.hit_count.shape[0]:  # a body larger than the CPU's hit rows was added
            self._allocate_hits()
            self._launches.clear()
        key = (id(state_in), id(state_out), id(control), id(contacts.pair_list), id(contacts.wall_slots),
               id(contacts.wall_candidate), id(contacts.wall_gap), id(contacts.moved), contacts.layout_version,
               m.multisphere, control.version, float(dt))
        entry = self._launches.get(key)
        if entry is None:
            if len(self._launches) > 16:
                self._launches.clear()
            entry = self._launches[key] = self._record(state_in, state_out, control, contacts, dt)
        launches, dims = entry
        if dims["forces"] != m.n_live:  # bodies inserted or slots re-sorted: same arrays, another dimension
            dims.update(self._dims())
            for name, launch in launches.items():
                launch.set_dim(dims[name])
        for launch in launches.values():
            launch.launch()

    def read_diagnostics(self, reset: bool = True) -> dict:
        """Running maxima since the last reset: overlap / radius, speed [m/s], non-finite state, group overflows."""
        v = self.diagnostics.numpy().astype(float)
        if reset:
            self.diagnostics.zero_()
        return {"max_overlap_fraction": v[I.DIAG_OVERLAP], "nonfinite": bool(v[I.DIAG_NONFINITE] > 0),
                "max_speed_m_s": v[I.DIAG_SPEED], "group_overflows": int(v[I.DIAG_GROUP_OVERFLOW]),
                "max_damping_rate_dt": v[I.DIAG_DAMPING_RATE]}

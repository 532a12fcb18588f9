"""Explicit DEM solver: neighbour lists, contact kernels and integration, one step at a time."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import kernels as K
from .model import Model


def _wall_reach(model: Model) -> np.ndarray:
    """Largest distance of each wall's vertices from its frame origin [m] (bounds rotation sweeps)."""
    return np.array([np.linalg.norm(w.vertices, axis=1).max() if len(w.vertices) else 0.0 for w in model.walls])


class Solver:
    """Advances a :class:`Model` in place by a fixed time step ``dt`` [s].

    Sphere-sphere contacts come from a half Verlet list built with Warp's hash
    grid and kept until some sphere has moved, or some wall has swept, half the
    ``skin`` [m] (default 0.25 x the largest sphere radius).  Lists grow
    automatically when a sphere has more neighbours than they hold.  With
    ``adaptive_skin`` the skin widens (up to one largest radius) while lists
    last fewer than ~10 steps (pouring) and narrows again (down to 0.1 radius)
    once they last over ~80 (settled), trading list length against rebuilds.
    ``parallel_contact_damping=False`` turns off the damping scale of
    contacts acting in parallel (see :mod:`fjfsim.kernels`), as in codes that
    do not correct it.
    """

    def __init__(
        self,
        model: Model,
        dt: float,
        gravity=(0.0, 0.0, -9.81),
        skin: float | None = None,
        neighbor_capacity: int = 16,
        wall_candidate_capacity: int = 16,
        max_wall_contacts: int = 4,
        parallel_contact_damping: bool = True,
        adaptive_skin: bool = True,
    ):
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"time step dt = {dt!r} s must be positive")
        self.model = model
        self.device = model.device
        self.dt = float(dt)
        self.gravity = np.asarray(gravity, dtype=float)
        self._skin = skin
        self.neighbor_capacity = int(neighbor_capacity)
        self.wall_candidate_capacity = int(wall_candidate_capacity)
        self.max_wall_contacts = int(max_wall_contacts)
        self.parallel_contact_damping = bool(parallel_contact_damping)
        self.adaptive_skin = bool(adaptive_skin)
        self._skin_scale = 1.0
        self._steps_since_build = 0
        self.n_builds = 0
        self._grid = None
        self._wall_reach = _wall_reach(model)
        self._wall_sweep = 0.0
        self._needs_build = True
        d = self.device
        self._max_disp_sq = wp.zeros(1, dtype=float, device=d)
        self._required = wp.zeros(1, dtype=int, device=d)
        self._wall_offsets = wp.array(model.wall_triangle_offset or [0], dtype=int, device=d)
        self._allocate()
        self._wall_sweep_step = self._wall_sweep_per_step()

    # -- set-up --------------------------------------------------------------
    @property
    def skin(self) -> float:
        """Current Verlet skin [m]."""
        return self._base_skin * self._skin_scale

    @property
    def _base_skin(self) -> float:
        return self._skin if self._skin is not None else 0.25 * self.model.max_radius

    def _adapt_skin(self):
        if not self.adaptive_skin or self.n_builds == 0 or self.model.max_radius <= 0:
            return
        base = self._base_skin
        lo, hi = 0.1 * self.model.max_radius / base, 1.0 * self.model.max_radius / base
        if self._steps_since_build < 10:
            self._skin_scale = min(self._skin_scale * 1.5, hi)
        elif self._steps_since_build > 80:
            self._skin_scale = max(self._skin_scale / 1.25, lo)

    def params(self) -> K.StepParameters:
        p = K.StepParameters()
        p.dt = self.dt
        p.gravity = wp.vec3(*self.gravity)
        p.multisphere = int(self.model.multisphere and self.parallel_contact_damping)
        p.n_walls = len(self.model.walls)
        return p

    def _neighbor_arrays(self, capacity: int) -> K.NeighborArrays:
        ns, d = max(self.model.sphere_capacity, 1), self.device
        a = K.NeighborArrays()
        a.index = wp.zeros((ns, capacity), dtype=int, device=d)
        a.count = wp.zeros(ns, dtype=int, device=d)
        a.history = wp.zeros((ns, capacity), dtype=wp.vec3, device=d)
        a.state = wp.zeros((ns, capacity), dtype=wp.vec4, device=d)
        a.stiffness = wp.zeros((ns, capacity), dtype=float, device=d)
        a.normal = wp.zeros((ns, capacity), dtype=wp.vec3, device=d)
        a.group_stiffness = wp.zeros((ns, capacity), dtype=float, device=d)
        return a

    def _wall_contact_arrays(self) -> K.WallContactArrays:
        ns, d = max(self.model.sphere_capacity, 1), self.device
        mc = self.max_wall_contacts
        c = K.WallContactArrays()
        c.candidate = wp.zeros((ns, self.wall_candidate_capacity), dtype=int, device=d)
        c.n_candidate = wp.zeros(ns, dtype=int, device=d)
        c.slot_wall = wp.full((ns, mc), -1, dtype=int, device=d)
        c.slot_normal = wp.zeros((ns, mc), dtype=wp.vec3, device=d)
        c.slot_history = wp.zeros((ns, mc), dtype=wp.vec3, device=d)
        c.slot_state = wp.zeros((ns, mc), dtype=wp.vec4, device=d)
        c.n_contact = wp.zeros(ns, dtype=int, device=d)
        c.wall = wp.zeros((ns, mc), dtype=int, device=d)
        c.normal = wp.zeros((ns, mc), dtype=wp.vec3, device=d)
        c.overlap = wp.zeros((ns, mc), dtype=float, device=d)
        c.history = wp.zeros((ns, mc), dtype=wp.vec3, device=d)
        c.state = wp.zeros((ns, mc), dtype=wp.vec4, device=d)
        c.stiffness = wp.zeros((ns, mc), dtype=float, device=d)
        c.group_stiffness = wp.zeros((ns, mc), dtype=float, device=d)
        return c

    def _allocate(self):
        g = K.ContactGroups()
        nb = max(self.model.body_capacity, 1)
        g.capacity = 16
        g.other = wp.zeros((nb, g.capacity), dtype=int, device=self.device)
        g.tensor = wp.zeros((nb, g.capacity), dtype=wp.mat33, device=self.device)
        self.contact_groups = g
        self.neighbors = self._neighbor_arrays(self.neighbor_capacity)
        self._spare = self._neighbor_arrays(self.neighbor_capacity)
        self.wall_contacts = self._wall_contact_arrays()

    def mark_dirty(self):
        """Force a neighbour-list rebuild before the next step (after inserting or moving bodies by hand)."""
        self._needs_build = True

    # -- neighbour lists -------------------------------------------------------
    def _grid_for(self, n: int, cell: float):
        dim = int(np.clip(round((4.0 * max(n, 1)) ** (1.0 / 3.0)), 8, 128))
        if self._grid is None or self._grid_dim != dim:
            self._grid = wp.HashGrid(dim, dim, dim, device=self.device)
            self._grid_dim = dim
        return self._grid

    def rebuild(self):
        """Rebuild the sphere-pair list and the wall candidate list at the current positions."""
        m = self.model
        n = m.n_spheres
        if n == 0:
            self._needs_build = False
            return
        if not self._needs_build:
            self._adapt_skin()
        self._steps_since_build = 0
        skin = self.skin
        cell = 2.0 * m.max_radius + skin
        while True:
            grid = self._grid_for(n, cell)
            grid.build(m.spheres.position[:n], cell)
            self._required.zero_()
            wp.launch(
                K.build_neighbor_list,
                dim=n,
                inputs=[grid.id, m.bodies, m.spheres, m.max_radius, skin, self.neighbors],
                outputs=[self._spare, self.neighbor_capacity, self._required],
                device=self.device,
            )
            need = int(self._required.numpy()[0])
            if need == 0:
                break
            # grow and redo from the unchanged old list
            self.neighbor_capacity = int(need * 1.25) + 2
            old = self.neighbors
            grown = self._neighbor_arrays(self.neighbor_capacity)
            _copy_columns(old, grown)
            self.neighbors = grown
            self._spare = self._neighbor_arrays(self.neighbor_capacity)
        self.neighbors, self._spare = self._spare, self.neighbors
        if m.walls:
            while True:
                self._required.zero_()
                wp.launch(
                    K.build_wall_candidates,
                    dim=n,
                    inputs=[m.bodies, m.spheres, m.wall_arrays, self._wall_offsets, len(m.walls), skin],
                    outputs=[self.wall_contacts, self.wall_candidate_capacity, self._required],
                    device=self.device,
                )
                need = int(self._required.numpy()[0])
                if need == 0:
                    break
                self.wall_candidate_capacity = int(need * 1.25) + 2
                old = self.wall_contacts
                self.wall_contacts = self._wall_contact_arrays()
                for name in ("slot_wall", "slot_normal", "slot_history"):
                    getattr(self.wall_contacts, name).assign(getattr(old, name))
        self._wall_sweep = 0.0
        self._needs_build = False
        self.n_builds += 1

    # -- stepping --------------------------------------------------------------
    def set_wall_motion(self, name: str, velocity=None, angular_velocity=None):
        """Prescribe a wall's velocity [m/s] and angular velocity [rad/s] from now on (kinematic wall)."""
        m = self.model
        k = m.wall_index(name)
        self.pull_wall_state()
        if velocity is not None:
            m.walls[k].velocity = np.asarray(velocity, dtype=float)
        if angular_velocity is not None:
            m.walls[k].angular_velocity = np.asarray(angular_velocity, dtype=float)
        m.push_wall_state()
        self._wall_sweep_step = self._wall_sweep_per_step()

    def pull_wall_state(self):
        """Copy the device wall poses back into the host-side :class:`Wall` objects."""
        m = self.model
        if not m.walls:
            return
        pos = m.wall_arrays.position.numpy()
        rot = m.wall_arrays.orientation.numpy()
        for k, w in enumerate(m.walls):
            w.position = pos[k].astype(float)
            w.orientation = rot[k].astype(float)

    def _wall_sweep_per_step(self) -> float:
        m = self.model
        if not m.walls:
            return 0.0
        return max(
            (np.linalg.norm(w.velocity) + np.linalg.norm(w.angular_velocity) * r) * self.dt
            for w, r in zip(m.walls, self._wall_reach)
        )

    def _record_step_launches(self):
        """Pre-packed kernel launches of one step (``wp.Launch``), re-recorded when sizes or lists change."""
        m = self.model
        n_s, n_b, d = m.n_spheres, m.n_bodies, self.device
        p = self.params()
        nbr = self.neighbors
        rec = lambda kernel, dim, inputs, outputs=(): wp.launch(kernel, dim=dim, inputs=inputs, outputs=list(outputs), device=d, record_cmd=True)
        self._kinematics = rec(K.update_sphere_positions, n_s, [m.bodies, m.spheres], [self._max_disp_sq])
        pair_forces, wall_forces = K.force_kernels(m.contact_law)
        forces = []
        if p.multisphere:
            forces.append(rec(K.pair_geometry, n_s, [m.bodies, m.spheres, m.pairs, nbr]))
            forces.append(rec(K.pair_group_stiffness, n_b, [m.bodies, m.spheres, nbr, self.contact_groups]))
        forces.append(rec(pair_forces, n_s, [p, m.pairs, m.spheres, m.bodies, nbr]))
        if m.walls:
            wc = self.wall_contacts
            forces.append(rec(K.wall_detect, n_s, [p, m.bodies, m.spheres, m.wall_arrays, m.pairs, self.max_wall_contacts, wc]))
            if p.multisphere:
                forces.append(rec(K.wall_group_stiffness, n_b, [m.bodies, wc]))
            forces.append(rec(wall_forces, n_s, [p, m.pairs, m.spheres, m.wall_arrays, self.max_wall_contacts, m.bodies, wc]))
            forces.append(rec(K.integrate_walls, len(m.walls), [p, m.wall_arrays]))
        forces.append(rec(K.integrate_bodies, n_b, [p, m.bodies]))
        self._force_launches = forces
        self._recorded_for = self._launch_key()

    def _launch_key(self):
        """What the recorded launches depend on: sizes in use and the list arrays they point to."""
        m = self.model
        return (m.n_spheres, m.n_bodies, id(self.neighbors), id(self.wall_contacts), m.multisphere)

    def _ensure_launches(self):
        if getattr(self, "_recorded_for", None) != self._launch_key():
            self._record_step_launches()

    def step(self):
        """Advance the model by one time step dt."""
        m = self.model
        if m.n_spheres == 0:
            return
        self._ensure_launches()
        self._max_disp_sq.zero_()
        self._kinematics.launch()
        moved = math.sqrt(float(self._max_disp_sq.numpy()[0]))
        if self._needs_build or moved + self._wall_sweep > 0.5 * self.skin:
            self.rebuild()
            self._ensure_launches()
        for launch in self._force_launches:
            launch.launch()
        self._steps_since_build += 1
        if m.walls:
            self._wall_sweep += self._wall_sweep_step


def _copy_columns(src: K.NeighborArrays, dst: K.NeighborArrays):
    """Copy a neighbour list into one of larger capacity (same rows, first columns)."""
    k = src.index.shape[1]
    for name in ("index", "history", "state"):
        host = getattr(dst, name).numpy()
        host[:, :k] = getattr(src, name).numpy()
        getattr(dst, name).assign(host)
    dst.count.assign(src.count)

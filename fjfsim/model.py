"""Static model (materials, pair tables, clump geometry, walls) and per-step state.

Bodies (clumps) and their sphere elements live in preallocated slots.  Slots are
handed out append-only (a particle factory fills them over time); a removed
body is marked inactive and its slot is not reused.  The spheres of one body
occupy a contiguous index range, which the solver relies on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

from .contact import SLOTS, PairParameters, damping_ratio
from .extensions import contact_law
from .materials import MaterialTable, effective_shear, effective_young
from .shapes import ClumpShape

PARKED = 1.0e4  # [m] where inactive spheres are parked, far from any scene


@wp.struct
class BodyArrays:
    """Per body (clump), shape (body_capacity,)."""

    mass: wp.array(dtype=float)  # [kg]
    inertia: wp.array(dtype=wp.vec3)  # principal moments, body frame [kg m^2]
    material: wp.array(dtype=int)
    sphere_start: wp.array(dtype=int)
    sphere_count: wp.array(dtype=int)
    active: wp.array(dtype=int)  # 1 simulated, 0 empty or removed
    position: wp.array(dtype=wp.vec3)  # centre of mass [m]
    orientation: wp.array(dtype=wp.quat)  # body -> world
    velocity: wp.array(dtype=wp.vec3)  # [m/s]
    angular_velocity: wp.array(dtype=wp.vec3)  # world frame [rad/s]
    angular_momentum: wp.array(dtype=wp.vec3)  # L = I_w omega, world frame, the integrated quantity [kg m^2/s]
    velocity_change: wp.array(dtype=wp.vec3)  # change of velocity over the last step [m/s]
    angular_velocity_change: wp.array(dtype=wp.vec3)  # change of angular velocity over the last step [rad/s]
    force: wp.array(dtype=wp.vec3)  # accumulated contact force [N]
    torque: wp.array(dtype=wp.vec3)  # accumulated contact torque [N m]
    rolling_torque: wp.array(dtype=float)  # sum of mu_r F_n R over contacts [N m], acts along -omega_hat


@wp.struct
class SphereArrays:
    """Per sphere element, shape (sphere_capacity,)."""

    body: wp.array(dtype=int)
    offset: wp.array(dtype=wp.vec3)  # centre in the body frame [m]
    radius: wp.array(dtype=float)  # [m]
    position: wp.array(dtype=wp.vec3)  # world centre, updated every step [m]
    position_at_build: wp.array(dtype=wp.vec3)  # world centre when the neighbour lists were built [m]


@wp.struct
class WallArrays:
    """Triangle-mesh walls. Triangles of all walls are concatenated, shape (n_triangles,)."""

    v0: wp.array(dtype=wp.vec3)  # vertices in the wall's own frame [m]
    v1: wp.array(dtype=wp.vec3)
    v2: wp.array(dtype=wp.vec3)
    triangle_wall: wp.array(dtype=int)
    # per wall, shape (n_walls,)
    material: wp.array(dtype=int)
    position: wp.array(dtype=wp.vec3)  # origin of the wall frame [m]
    orientation: wp.array(dtype=wp.quat)
    velocity: wp.array(dtype=wp.vec3)  # of the frame origin [m/s]
    angular_velocity: wp.array(dtype=wp.vec3)  # about the frame origin [rad/s]
    mesh: wp.array(dtype=wp.uint64)  # BVH of each wall, in its own frame


@dataclass
class Wall:
    """A kinematic triangle-mesh wall; the solver moves it with its velocity and angular velocity."""

    name: str
    vertices: np.ndarray  # (V, 3) in the wall frame [m]
    faces: np.ndarray  # (F, 3)
    material: str
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))  # x, y, z, w
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def from_trimesh(cls, name, mesh, material, **kw):
        return cls(name, np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), material, **kw)

    @classmethod
    def from_file(cls, name, path, material, scale: float = 1.0, **kw):
        """A wall from an STL/OBJ/PLY file; ``scale`` converts its units to metres (0.001 for a CAD file in mm)."""
        import trimesh

        mesh = trimesh.load(str(path), force="mesh")
        return cls(name, np.asarray(mesh.vertices, float) * scale, np.asarray(mesh.faces, np.int64), material, **kw)


class Model:
    """Everything that does not change every step, plus the body/sphere slot storage.

    Built by :class:`ModelBuilder`.  ``n_bodies`` / ``n_spheres`` are the slots in use.
    """

    def __init__(self, materials: MaterialTable, walls: list[Wall], body_capacity: int, sphere_capacity: int, device):
        self.device = wp.get_device(device)
        self.materials = materials
        self.walls = walls
        self.body_capacity = int(body_capacity)
        self.sphere_capacity = int(sphere_capacity)
        self.n_bodies = 0
        self.n_spheres = 0
        self.shapes: list[ClumpShape | None] = []
        self.max_radius = 0.0
        self.min_radius = np.inf
        self.multisphere = False
        d = self.device
        nb, ns = max(self.body_capacity, 1), max(self.sphere_capacity, 1)

        b = BodyArrays()
        b.mass = wp.ones(nb, dtype=float, device=d)
        b.inertia = wp.array(np.ones((nb, 3)), dtype=wp.vec3, device=d)
        b.material = wp.zeros(nb, dtype=int, device=d)
        b.sphere_start = wp.zeros(nb, dtype=int, device=d)
        b.sphere_count = wp.zeros(nb, dtype=int, device=d)
        b.active = wp.zeros(nb, dtype=int, device=d)
        b.position = wp.zeros(nb, dtype=wp.vec3, device=d)
        q = np.zeros((nb, 4))
        q[:, 3] = 1.0
        b.orientation = wp.array(q, dtype=wp.quat, device=d)
        b.velocity = wp.zeros(nb, dtype=wp.vec3, device=d)
        b.angular_velocity = wp.zeros(nb, dtype=wp.vec3, device=d)
        b.angular_momentum = wp.zeros(nb, dtype=wp.vec3, device=d)
        b.velocity_change = wp.zeros(nb, dtype=wp.vec3, device=d)
        b.angular_velocity_change = wp.zeros(nb, dtype=wp.vec3, device=d)
        b.force = wp.zeros(nb, dtype=wp.vec3, device=d)
        b.torque = wp.zeros(nb, dtype=wp.vec3, device=d)
        b.rolling_torque = wp.zeros(nb, dtype=float, device=d)
        self.bodies = b

        s = SphereArrays()
        s.body = wp.zeros(ns, dtype=int, device=d)
        s.offset = wp.zeros(ns, dtype=wp.vec3, device=d)
        s.radius = wp.zeros(ns, dtype=float, device=d)
        s.position = wp.array(np.full((ns, 3), PARKED), dtype=wp.vec3, device=d)
        s.position_at_build = wp.array(np.full((ns, 3), PARKED), dtype=wp.vec3, device=d)
        self.spheres = s

        self.pairs = self._pair_parameters()
        self.contact_law = contact_law(materials.extensions)
        self._build_walls()

    # -- materials -----------------------------------------------------------
    def _pair_parameters(self) -> PairParameters:
        mats = self.materials.materials
        n = len(mats)
        table = {k: np.zeros(n * n) for k in ("E", "G", "zeta", "mu_s", "mu_r")}
        for a, ma in enumerate(mats):
            for c, mc in enumerate(mats):
                k = a * n + c
                table["E"][k] = effective_young(ma, mc)
                table["G"][k] = effective_shear(ma, mc)
                pair = self.materials.pairs.get((ma.name, mc.name))
                if pair is None:
                    continue  # checked lazily: a missing pair is an error only if both materials meet
                table["zeta"][k] = damping_ratio(pair.restitution)
                table["mu_s"][k] = pair.static_friction
                table["mu_r"][k] = pair.rolling_friction
        p = PairParameters()
        d = self.device
        p.young_eff = wp.array(table["E"], dtype=float, device=d)
        p.shear_eff = wp.array(table["G"], dtype=float, device=d)
        p.damping_ratio = wp.array(table["zeta"], dtype=float, device=d)
        p.static_friction = wp.array(table["mu_s"], dtype=float, device=d)
        p.rolling_friction = wp.array(table["mu_r"], dtype=float, device=d)
        slots = {slot: np.zeros((n * n, 4)) for slot in SLOTS}
        for setting in self.materials.extensions:
            for a, ma in enumerate(mats):
                for c, mc in enumerate(mats):
                    pair = self.materials.pairs.get((ma.name, mc.name))
                    if pair is not None:
                        slots[setting.extension.slot][a * n + c] = setting.pack(pair)
        for slot, values in slots.items():
            setattr(p, f"{slot}_parameters", wp.array(values, dtype=wp.vec4, device=d))
        p.n_materials = n
        return p

    # -- walls ---------------------------------------------------------------
    def _build_walls(self):
        d = self.device
        w = WallArrays()
        v0, v1, v2, tw = [], [], [], []
        self._meshes = []  # keep the wp.Mesh objects alive
        self.wall_triangle_offset = []
        offset = 0
        for k, wall in enumerate(self.walls):
            self.materials.index(wall.material)
            verts = np.asarray(wall.vertices, dtype=np.float32)
            faces = np.asarray(wall.faces, dtype=np.int32)
            v0.append(verts[faces[:, 0]])
            v1.append(verts[faces[:, 1]])
            v2.append(verts[faces[:, 2]])
            tw.append(np.full(len(faces), k, dtype=np.int32))
            self._meshes.append(
                wp.Mesh(
                    points=wp.array(verts, dtype=wp.vec3, device=d),
                    indices=wp.array(faces.reshape(-1), dtype=int, device=d),
                )
            )
            self.wall_triangle_offset.append(offset)
            offset += len(faces)
        self.n_triangles = offset
        cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape, np.float32)
        w.v0 = wp.array(cat(v0, (1, 3)), dtype=wp.vec3, device=d)
        w.v1 = wp.array(cat(v1, (1, 3)), dtype=wp.vec3, device=d)
        w.v2 = wp.array(cat(v2, (1, 3)), dtype=wp.vec3, device=d)
        w.triangle_wall = wp.array(cat(tw, (1,)).astype(np.int32), dtype=int, device=d)
        nw = max(len(self.walls), 1)
        w.material = wp.array(
            [self.materials.index(x.material) for x in self.walls] or [0], dtype=int, device=d
        )
        w.position = wp.zeros(nw, dtype=wp.vec3, device=d)
        w.orientation = wp.zeros(nw, dtype=wp.quat, device=d)
        w.velocity = wp.zeros(nw, dtype=wp.vec3, device=d)
        w.angular_velocity = wp.zeros(nw, dtype=wp.vec3, device=d)
        w.mesh = wp.array([m.id for m in self._meshes] or [0], dtype=wp.uint64, device=d)
        self.wall_arrays = w
        self.push_wall_state()

    def wall_index(self, name: str) -> int:
        for k, w in enumerate(self.walls):
            if w.name == name:
                return k
        raise KeyError(f"no wall named {name!r}; walls: {[w.name for w in self.walls]}")

    def push_wall_state(self):
        """Copy the host-side wall poses and velocities to the device arrays."""
        if not self.walls:
            return
        w = self.wall_arrays
        w.position.assign(np.array([x.position for x in self.walls], dtype=np.float32))
        w.orientation.assign(np.array([x.orientation for x in self.walls], dtype=np.float32))
        w.velocity.assign(np.array([x.velocity for x in self.walls], dtype=np.float32))
        w.angular_velocity.assign(np.array([x.angular_velocity for x in self.walls], dtype=np.float32))

    # -- bodies --------------------------------------------------------------
    def add_bodies(self, shapes, material: str, positions, orientations=None, velocities=None, angular_velocities=None):
        """Fill the next free slots with clumps; returns their body indices.

        positions [m] (n, 3); orientations quaternions x, y, z, w (n, 4);
        velocities [m/s] and angular_velocities [rad/s] (n, 3), world frame.
        """
        shapes = list(shapes)
        n = len(shapes)
        positions = np.asarray(positions, dtype=float).reshape(n, 3)
        orientations = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)) if orientations is None else np.asarray(orientations, float).reshape(n, 4)
        velocities = np.zeros((n, 3)) if velocities is None else np.asarray(velocities, float).reshape(n, 3)
        angular_velocities = np.zeros((n, 3)) if angular_velocities is None else np.asarray(angular_velocities, float).reshape(n, 3)
        n_new_spheres = sum(s.n_spheres for s in shapes)
        if self.n_bodies + n > self.body_capacity or self.n_spheres + n_new_spheres > self.sphere_capacity:
            raise RuntimeError(
                f"model capacity exceeded: {self.n_bodies + n} bodies / {self.n_spheres + n_new_spheres} spheres "
                f"for a capacity of {self.body_capacity} / {self.sphere_capacity}"
            )
        mat = self.materials.index(material)
        density = self.materials.materials[mat].density
        b0, s0 = self.n_bodies, self.n_spheres
        starts, counts, masses, inertias = [], [], [], []
        s_body, s_off, s_rad, s_pos = [], [], [], []
        s = s0
        for k, shape in enumerate(shapes):
            starts.append(s)
            counts.append(shape.n_spheres)
            masses.append(shape.mass(density))
            inertias.append(shape.inertia(density))
            s_body.extend([b0 + k] * shape.n_spheres)
            s_off.append(shape.offsets)
            s_rad.append(shape.radii)
            s_pos.append(_rotate(orientations[k], shape.offsets) + positions[k])
            s += shape.n_spheres
            self.shapes.append(shape)
            self.max_radius = max(self.max_radius, float(shape.radii.max()))
            self.min_radius = min(self.min_radius, float(shape.radii.min()))
            self.multisphere |= shape.n_spheres > 1
        bs, ss = slice(b0, b0 + n), slice(s0, s0 + n_new_spheres)
        B, S = self.bodies, self.spheres
        _write(B.mass, bs, masses)
        _write(B.inertia, bs, inertias)
        _write(B.material, bs, [mat] * n)
        _write(B.sphere_start, bs, starts)
        _write(B.sphere_count, bs, counts)
        _write(B.active, bs, [1] * n)
        _write(B.position, bs, positions)
        _write(B.orientation, bs, orientations / np.linalg.norm(orientations, axis=1, keepdims=True))
        _write(B.velocity, bs, velocities)
        _write(B.angular_velocity, bs, angular_velocities)
        unit = orientations / np.linalg.norm(orientations, axis=1, keepdims=True)
        spin = [
            _rotate(q, np.asarray(inertia) * _rotate(q * [-1, -1, -1, 1], w)[0])[0]
            for q, inertia, w in zip(unit, inertias, angular_velocities)
        ]
        _write(B.angular_momentum, bs, spin)
        _write(B.velocity_change, bs, np.zeros((n, 3)))
        _write(B.angular_velocity_change, bs, np.zeros((n, 3)))
        _write(S.body, ss, s_body)
        _write(S.offset, ss, np.concatenate(s_off))
        _write(S.radius, ss, np.concatenate(s_rad))
        _write(S.position, ss, np.concatenate(s_pos))
        self.n_bodies += n
        self.n_spheres += n_new_spheres
        return np.arange(b0, b0 + n)

    def remove_bodies(self, indices):
        """Mark bodies inactive (they leave the simulation); their slots are not reused."""
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size == 0:
            return
        active = self.bodies.active.numpy()
        active[idx] = 0
        self.bodies.active.assign(active)
        starts = self.bodies.sphere_start.numpy()[idx]
        counts = self.bodies.sphere_count.numpy()[idx]
        pos = self.spheres.position.numpy()
        for s, c in zip(starts, counts):
            # park each removed sphere at its own far-away spot so it never meets anything
            pos[s : s + c] = PARKED + 10.0 * np.arange(s, s + c)[:, None]
        self.spheres.position.assign(pos)

    def body_masses(self) -> np.ndarray:
        return self.bodies.mass.numpy()[: self.n_bodies]

    def active_mask(self) -> np.ndarray:
        return self.bodies.active.numpy()[: self.n_bodies].astype(bool)


def _rotate(q_xyzw, v):
    """Rotate vectors v (n, 3) by the unit quaternion q (x, y, z, w)."""
    q = np.asarray(q_xyzw, dtype=float)
    u, w = q[:3], q[3]
    v = np.atleast_2d(v)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _write(array: wp.array, sl: slice, values):
    host = array.numpy()
    host[sl] = np.asarray(values).reshape(host[sl].shape)
    array.assign(host)


class ModelBuilder:
    """Collects materials, walls and initial clumps; :meth:`finalize` allocates the device model."""

    def __init__(self, materials: MaterialTable):
        self.materials = materials
        self.walls: list[Wall] = []
        self._clumps = []

    def add_wall(self, wall: Wall) -> int:
        self.materials.index(wall.material)
        self.walls.append(wall)
        return len(self.walls) - 1

    def add_clump(self, shape: ClumpShape, material: str, position, orientation=(0, 0, 0, 1), velocity=(0, 0, 0), angular_velocity=(0, 0, 0)):
        self.materials.index(material)
        self._clumps.append((shape, material, position, orientation, velocity, angular_velocity))
        return len(self._clumps) - 1

    def finalize(self, device="cpu", body_capacity: int | None = None, sphere_capacity: int | None = None) -> Model:
        nb = len(self._clumps)
        ns = sum(c[0].n_spheres for c in self._clumps)
        model = Model(self.materials, self.walls, max(nb, body_capacity or 0), max(ns, sphere_capacity or 0), device)
        k = 0
        while k < nb:  # consecutive runs of one material keep the builder's order
            run = [c for c in self._clumps[k:]]
            end = next((m for m, c in enumerate(run) if c[1] != run[0][1]), len(run))
            group = run[:end]
            model.add_bodies(
                [c[0] for c in group], group[0][1], [c[2] for c in group], [c[3] for c in group],
                [c[4] for c in group], [c[5] for c in group],
            )
            k += end
        return model

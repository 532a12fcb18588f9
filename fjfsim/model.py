"""The static model, the per-step state and the control of a DEM run (the split of Newton).

* :class:`Model` -- what does not change from one step to the next: materials and their pair tables,
  the contact law, the walls' meshes, and the body and sphere slots (mass, inertia, material, the
  clump's sphere elements). Built by :class:`ModelBuilder`; a particle factory adds bodies later and
  a scene removes them, between steps.
* :class:`State` -- what a step advances: body poses, momenta and velocities, sphere centres, wall
  poses. ``model.state()`` makes one; a solver steps ``state_in`` into ``state_out``.
* :class:`Control` -- what is prescribed: each wall's velocity and angular velocity.

Words: a *body* is a rigid particle (a fruit), its shape a multisphere *clump* of *spheres* (elements).
Bodies are identified by their **id**, the order in which they were added (0, 1, ...). They live in
*slots*; the contact search re-sorts slots spatially (:mod:`fjfsim.contacts`), so a slot index is
not an id: ``model.slot_of_id`` maps one to the other, and the spheres of one body always occupy a
contiguous slot range. Removed bodies are inactive; sorting moves them behind the active ones, so
kernels run over the first ``model.n_live`` slots only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

from .contact import PairParameters, damping_ratio, restitution_correction
from .extensions import contact_law
from .checks import ParameterError
from .errors import UserError
from .materials import MaterialTable, effective_shear, effective_young
from .rotations import rotate, rotate_inverse
from .shapes import ClumpShape


@dataclass
class Wall:
    """A kinematic triangle-mesh wall, moved by its velocity and angular velocity (:class:`Control`)."""

    name: str
    vertices: np.ndarray  # (V, 3) in the wall frame [m]
    faces: np.ndarray  # (F, 3)
    material: str
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # initial frame origin [m]
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))  # x, y, z, w
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # initial [m/s]
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # initial, about the origin [rad/s]

    @classmethod
    def from_trimesh(cls, name, mesh, material, **kw):
        return cls(name, np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), material, **kw)

    @classmethod
    def from_file(cls, name, path, material, scale: float = 1.0, **kw):
        """A wall from an STL/OBJ/PLY file; ``scale`` converts its units to metres (0.001 for a CAD file in mm)."""
        import trimesh

        mesh = trimesh.load(str(path), force="mesh")
        return cls(name, np.asarray(mesh.vertices, float) * scale, np.asarray(mesh.faces, np.int64), material, **kw)

    @property
    def reach(self) -> float:
        """Largest distance of a vertex from the frame origin [m] (bounds how far a rotation sweeps)."""
        return float(np.linalg.norm(self.vertices, axis=1).max()) if len(self.vertices) else 0.0



@wp.struct
class ModelArrays:
    """The :class:`Model`'s slot arrays and wall triangles as one step-kernel argument (units: :class:`Model`)."""

    body_mass: wp.array(dtype=float)
    body_inertia: wp.array(dtype=wp.vec3)
    body_material: wp.array(dtype=int)
    body_sphere_start: wp.array(dtype=int)
    body_sphere_count: wp.array(dtype=int)
    body_active: wp.array(dtype=int)
    body_reach: wp.array(dtype=float)
    sphere_body: wp.array(dtype=int)
    sphere_offset: wp.array(dtype=wp.vec3)
    sphere_radius: wp.array(dtype=float)
    triangle_v0: wp.array(dtype=wp.vec3)
    triangle_v1: wp.array(dtype=wp.vec3)
    triangle_v2: wp.array(dtype=wp.vec3)
    triangle_wall: wp.array(dtype=int)
    wall_material: wp.array(dtype=int)


@wp.struct
class StateArrays:
    """A :class:`State`'s arrays as one step-kernel argument (their units: :class:`State`); the list of a state's
    fields (:attr:`State.FIELDS`)."""

    body_position: wp.array(dtype=wp.vec3)
    body_orientation: wp.array(dtype=wp.quat)
    body_velocity: wp.array(dtype=wp.vec3)
    body_angular_velocity: wp.array(dtype=wp.vec3)
    body_angular_momentum: wp.array(dtype=wp.vec3)
    body_velocity_change: wp.array(dtype=wp.vec3)
    body_angular_velocity_change: wp.array(dtype=wp.vec3)
    sphere_position: wp.array(dtype=wp.vec3)
    wall_position: wp.array(dtype=wp.vec3)
    wall_orientation: wp.array(dtype=wp.quat)
    max_point_speed: wp.array(dtype=float)
    body_damping_rate: wp.array(dtype=float)


def _kernel_arrays(owner, struct_type):
    """``owner``'s arrays of the fields of ``struct_type`` in one struct (made once: the arrays are never replaced)."""
    cached = owner.__dict__.get("_kernel_arrays")
    if cached is None:
        cached = struct_type()
        for name in struct_type.vars:
            setattr(cached, name, getattr(owner, name))
        owner._kernel_arrays = cached
    return cached


class State:
    """What one step advances, per body slot (shape (body_capacity,)), sphere slot or wall.

    ``body_velocity`` and ``body_angular_velocity`` are those of the last kick, at t - dt/2 (leapfrog),
    and ``*_change`` their change over it; ``body_angular_momentum`` L = I_w omega (world frame) is the
    integrated rotational quantity.
    """

    FIELDS = tuple(StateArrays.vars)

    INITIAL_POINT_SPEED = 1.0e3
    """[m/s] assumed before the first step has measured the largest point speed (widens the contact margin once)."""

    def __init__(self, model: Model):
        d, nb, ns, nw = model.device, model._nb, model._ns, model._nw
        self.body_position = wp.zeros(nb, dtype=wp.vec3, device=d)  # centre of mass [m]
        q = np.zeros((nb, 4))
        q[:, 3] = 1.0
        self.body_orientation = wp.array(q, dtype=wp.quat, device=d)  # body -> world (x, y, z, w)
        self.body_velocity = wp.zeros(nb, dtype=wp.vec3, device=d)  # [m/s]
        self.body_angular_velocity = wp.zeros(nb, dtype=wp.vec3, device=d)  # world frame [rad/s]
        self.body_angular_momentum = wp.zeros(nb, dtype=wp.vec3, device=d)  # [kg m^2/s]
        self.body_velocity_change = wp.zeros(nb, dtype=wp.vec3, device=d)  # [m/s]
        self.body_angular_velocity_change = wp.zeros(nb, dtype=wp.vec3, device=d)  # [rad/s]
        self.sphere_position = wp.zeros(ns, dtype=wp.vec3, device=d)  # world centre [m]
        self.wall_position = wp.array(np.array([w.position for w in model.walls] or [np.zeros(3)], np.float32),
                                      dtype=wp.vec3, device=d)  # frame origin [m]
        self.wall_orientation = wp.array(
            np.array([w.orientation for w in model.walls] or [[0, 0, 0, 1.0]], np.float32), dtype=wp.quat, device=d)
        # largest speed of a body's surface point in the last step [m/s] (sizes the contact margin)
        self.max_point_speed = wp.full(1, self.INITIAL_POINT_SPEED, dtype=float, device=d)
        # sum over the body's touching contacts of c_t (1/m + |r|^2/I_min) in the last step [1/s]: limits the
        # tangential dashpots of the next (fjfsim.kernels_forces.damping_scale)
        self.body_damping_rate = wp.zeros(nb, dtype=float, device=d)

    def kernel_arrays(self) -> StateArrays:
        """This state's arrays as one kernel argument."""
        return _kernel_arrays(self, StateArrays)

    def assign(self, other: State) -> None:
        """Copy ``other`` into this state."""
        for name in self.FIELDS:
            getattr(self, name).assign(getattr(other, name))

    def clone(self) -> dict:
        """A copy of every field (for snapshots)."""
        return {name: wp.clone(getattr(self, name)) for name in self.FIELDS}

    def restore(self, arrays: dict) -> None:
        for name, a in arrays.items():
            getattr(self, name).assign(a)


class Control:
    """What is prescribed, per wall: velocity of its frame origin [m/s] and angular velocity about it [rad/s]."""

    def __init__(self, model: Model):
        d = model.device
        self.model = model
        self.wall_velocity_host = np.array([w.velocity for w in model.walls] or [np.zeros(3)], float)
        self.wall_angular_velocity_host = np.array([w.angular_velocity for w in model.walls] or [np.zeros(3)], float)
        self.wall_velocity = wp.array(self.wall_velocity_host.astype(np.float32), dtype=wp.vec3, device=d)
        self.wall_angular_velocity = wp.array(self.wall_angular_velocity_host.astype(np.float32), dtype=wp.vec3, device=d)
        self.version = 0  # bumped at every change
        self._wall_speed = self._largest_wall_speed()

    def set_wall_motion(self, name: str, velocity=None, angular_velocity=None) -> None:
        """Prescribe a wall's velocity [m/s] and angular velocity [rad/s] from now on."""
        k = self.model.wall_index(name)
        if velocity is not None:
            self.wall_velocity_host[k] = np.asarray(velocity, float)
        if angular_velocity is not None:
            self.wall_angular_velocity_host[k] = np.asarray(angular_velocity, float)
        self.wall_velocity.assign(self.wall_velocity_host.astype(np.float32))
        self.wall_angular_velocity.assign(self.wall_angular_velocity_host.astype(np.float32))
        self.version += 1
        self._wall_speed = self._largest_wall_speed()

    def _largest_wall_speed(self) -> float:
        m = self.model
        if not m.walls:
            return 0.0
        return float((np.linalg.norm(self.wall_velocity_host, axis=1)
                      + np.linalg.norm(self.wall_angular_velocity_host, axis=1) * m.wall_reach).max())

    def wall_speed(self) -> float:
        """Largest speed of any wall point [m/s], |v_w| + |omega_w| x reach of the wall (kept from the last change)."""
        return self._wall_speed

    def wall_sweep(self, dt: float) -> float:
        """Largest distance any wall point moves in one step [m] (for the neighbour-list skin)."""
        return self.wall_speed() * dt


class Model:
    """Materials, pair tables, contact law, walls, and the body/sphere slots (built by :class:`ModelBuilder`).

    Per body slot, shape (body_capacity,): ``body_mass`` [kg], ``body_inertia`` principal moments in the
    body frame [kg m^2], ``body_material``, ``body_sphere_start``, ``body_sphere_count``, ``body_active``
    (1 simulated, 0 removed or empty), ``body_id``. Per sphere slot, shape (sphere_capacity,):
    ``sphere_body`` (its body's slot), ``sphere_offset`` centre in the body frame [m], ``sphere_radius`` [m].
    Host: ``max_radius`` and ``max_reach`` (largest sphere radius and ``body_reach`` of a body added [m]; the
    neighbour search's grid cells).
    """

    def __init__(self, materials: MaterialTable, walls: list[Wall], body_capacity: int, sphere_capacity: int, device):
        self.device = wp.get_device(device)
        self.materials = materials
        self.walls = list(walls)
        self.body_capacity = int(body_capacity)
        self.sphere_capacity = int(sphere_capacity)
        self._nb, self._ns, self._nw = max(self.body_capacity, 1), max(self.sphere_capacity, 1), max(len(self.walls), 1)
        self.n_bodies = 0  # ids handed out (bodies ever added)
        self.n_slots = 0  # body slots in use (active or removed)
        self.n_sphere_slots = 0
        self.n_live = 0  # leading body slots that may be active (all active ones lie below)
        self.n_live_spheres = 0
        self.version = 0  # bumped when bodies are added or removed (the contact lists must be rebuilt)
        self.shapes: list[ClumpShape] = []  # by id
        self.body_material_names: list[str] = []  # by id
        self.slot_of_id = np.zeros(0, dtype=np.int64)
        self._active_by_id = np.zeros(0, dtype=bool)
        self.max_radius = 0.0
        self.max_reach = 0.0  # largest body_reach of a body added [m]
        self.max_body_spheres = 0  # most spheres of a body added
        self.min_radius = np.inf
        self.multisphere = False
        self._initial: State | None = None
        d, nb, ns = self.device, self._nb, self._ns
        self.body_mass = wp.ones(nb, dtype=float, device=d)
        self.body_inertia = wp.array(np.ones((nb, 3)), dtype=wp.vec3, device=d)
        self.body_material = wp.zeros(nb, dtype=int, device=d)
        self.body_sphere_start = wp.zeros(nb, dtype=int, device=d)
        self.body_sphere_count = wp.zeros(nb, dtype=int, device=d)
        self.body_active = wp.zeros(nb, dtype=int, device=d)
        self.body_id = wp.zeros(nb, dtype=int, device=d)
        self.body_reach = wp.zeros(nb, dtype=float, device=d)  # farthest sphere surface from the centre of mass [m]
        self.sphere_body = wp.zeros(ns, dtype=int, device=d)
        self.sphere_offset = wp.zeros(ns, dtype=wp.vec3, device=d)
        self.sphere_radius = wp.zeros(ns, dtype=float, device=d)
        self.contact_law = contact_law(materials.extensions)
        self.pairs = self._pair_parameters()
        self.wall_reach = np.array([w.reach for w in self.walls])
        self._build_walls()

    # -- materials -----------------------------------------------------------
    def _pair_parameters(self) -> PairParameters:
        """Dense per-pair tables; a pair that is not defined is zero (the builder refuses bodies that would meet it)."""
        mats = self.materials.materials
        n = len(mats)
        cols = {k: np.zeros(n * n) for k in ("E", "G", "zeta", "b1", "b2", "mu_s", "mu_r")}
        law = self.contact_law
        slot_params = {slot: np.zeros((n * n, max(getattr(law, slot).n_params, 1))) for slot in ("cohesion", "friction", "rolling", "restitution")}
        for a, ma in enumerate(mats):
            for c, mc in enumerate(mats):
                k = a * n + c
                cols["E"][k] = effective_young(ma, mc)
                cols["G"][k] = effective_shear(ma, mc)
                pair = self.materials.pairs.get((ma.name, mc.name))
                if pair is None:
                    continue
                zeta = damping_ratio(pair.restitution)
                cols["zeta"][k] = zeta
                cols["b1"][k], cols["b2"][k] = restitution_correction(zeta)
                cols["mu_s"][k] = pair.static_friction
                cols["mu_r"][k] = pair.rolling_friction
                for setting in self.materials.extensions:
                    slot = setting.extension.slot
                    packed = setting.pack(pair)
                    width = getattr(law, slot).n_params
                    if len(packed) != width:
                        raise TypeError(f"extension {setting.extension.name!r} packs {len(packed)} parameters, its "
                                        f"sub-model declares {width}")
                    slot_params[slot][k, :width] = packed
        p = PairParameters()
        d = self.device
        p.young_eff = wp.array(cols["E"], dtype=float, device=d)
        p.shear_eff = wp.array(cols["G"], dtype=float, device=d)
        p.damping_ratio = wp.array(cols["zeta"], dtype=float, device=d)
        p.damping_b1 = wp.array(cols["b1"], dtype=float, device=d)
        p.damping_b2 = wp.array(cols["b2"], dtype=float, device=d)
        p.static_friction = wp.array(cols["mu_s"], dtype=float, device=d)
        p.rolling_friction = wp.array(cols["mu_r"], dtype=float, device=d)
        for slot, values in slot_params.items():
            setattr(p, f"{slot}_parameters", wp.array(values, dtype=float, device=d))
        p.n_materials = n
        return p

    def _check_pairs(self, material: str) -> None:
        """Every material a body of ``material`` can touch (walls, itself, other bodies) must have a pair."""
        others = {material, *self.body_material_names, *(w.material for w in self.walls)}
        missing = sorted(o for o in others if (material, o) not in self.materials.pairs)
        if missing:
            names = ", ".join(f"{min(material, o)}_{max(material, o)}" for o in missing)
            raise ParameterError(
                f"no contact parameters (restitution, static_friction, rolling_friction) for the material pair(s) "
                f"{names}: bodies of {material!r} touch {missing}; add material.{names.split(', ')[0]} to the material")

    # -- walls ---------------------------------------------------------------
    def _build_walls(self):
        d = self.device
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
            self._meshes.append(wp.Mesh(points=wp.array(verts, dtype=wp.vec3, device=d),
                                        indices=wp.array(faces.reshape(-1), dtype=int, device=d)))
            self.wall_triangle_offset.append(offset)
            offset += len(faces)
        self.n_triangles = offset
        cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape, np.float32)
        self.triangle_v0 = wp.array(cat(v0, (1, 3)), dtype=wp.vec3, device=d)  # vertices in the wall frame [m]
        self.triangle_v1 = wp.array(cat(v1, (1, 3)), dtype=wp.vec3, device=d)
        self.triangle_v2 = wp.array(cat(v2, (1, 3)), dtype=wp.vec3, device=d)
        self.triangle_wall = wp.array(cat(tw, (1,)).astype(np.int32), dtype=int, device=d)
        self.wall_material = wp.array([self.materials.index(x.material) for x in self.walls] or [0], dtype=int, device=d)
        self.wall_mesh = wp.array([m.id for m in self._meshes] or [0], dtype=wp.uint64, device=d)  # BVH, wall frame
        self.wall_first_triangle = wp.array(self.wall_triangle_offset or [0], dtype=int, device=d)

    def wall_index(self, name: str) -> int:
        for k, w in enumerate(self.walls):
            if w.name == name:
                return k
        raise KeyError(f"no wall named {name!r}; walls: {[w.name for w in self.walls]}")

    # -- state and control ---------------------------------------------------
    def kernel_arrays(self) -> ModelArrays:
        """The slot arrays and wall triangles as one kernel argument."""
        return _kernel_arrays(self, ModelArrays)

    def state(self) -> State:
        """A state holding the builder's bodies at their initial state (and the walls' initial poses)."""
        s = State(self)
        if self._initial is not None:
            s.assign(self._initial)
        return s

    def control(self) -> Control:
        return Control(self)

    # -- bodies --------------------------------------------------------------
    def add_bodies(self, states, shapes, material: str, positions, orientations=None, velocities=None,
                   angular_velocities=None) -> np.ndarray:
        """Fill the next free slots with clumps and write their initial state into every state of
        ``states`` (None: the model's initial state, for the builder); returns their ids.

        positions [m] (n, 3); orientations quaternions x, y, z, w (n, 4); velocities [m/s] and
        angular_velocities [rad/s] (n, 3), world frame.
        """
        shapes = list(shapes)
        n = len(shapes)
        self.materials.index(material)
        self._check_pairs(material)
        positions = np.asarray(positions, dtype=float).reshape(n, 3)
        q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)) if orientations is None else np.asarray(orientations, float).reshape(n, 4)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        v = np.zeros((n, 3)) if velocities is None else np.asarray(velocities, float).reshape(n, 3)
        w = np.zeros((n, 3)) if angular_velocities is None else np.asarray(angular_velocities, float).reshape(n, 3)
        n_new_spheres = sum(s.n_spheres for s in shapes)
        if self.n_slots + n > self.body_capacity or self.n_sphere_slots + n_new_spheres > self.sphere_capacity:
            raise RuntimeError(
                f"model capacity exceeded: {self.n_slots + n} bodies / {self.n_sphere_slots + n_new_spheres} spheres "
                f"for a capacity of {self.body_capacity} / {self.sphere_capacity}")
        mat = self.materials.index(material)
        density = self.materials.materials[mat].density
        b0, s0 = self.n_slots, self.n_sphere_slots
        masses = np.array([s.mass(density) for s in shapes])
        inertias = np.array([s.inertia(density) for s in shapes])
        counts = np.array([s.n_spheres for s in shapes])
        starts = s0 + np.concatenate([[0], np.cumsum(counts)[:-1]])
        sphere_body = np.repeat(np.arange(b0, b0 + n), counts)
        offsets = np.concatenate([s.offsets for s in shapes])
        radii = np.concatenate([s.radii for s in shapes])
        sphere_pos = np.concatenate([rotate(q[k], s.offsets) + positions[k] for k, s in enumerate(shapes)])
        # L = I_w omega = R I R^T omega
        spin = rotate(q, inertias * rotate_inverse(q, w))
        ids = np.arange(self.n_bodies, self.n_bodies + n)
        bs, ss = slice(b0, b0 + n), slice(s0, s0 + n_new_spheres)
        _write(self.body_mass, bs, masses)
        _write(self.body_inertia, bs, inertias)
        _write(self.body_material, bs, np.full(n, mat))
        _write(self.body_sphere_start, bs, starts)
        _write(self.body_sphere_count, bs, counts)
        _write(self.body_active, bs, np.ones(n))
        _write(self.body_id, bs, ids)
        _write(self.body_reach, bs, np.array([s.bounding_radius for s in shapes]))
        _write(self.sphere_body, ss, sphere_body)
        _write(self.sphere_offset, ss, offsets)
        _write(self.sphere_radius, ss, radii)
        initial = {"body_position": (bs, positions), "body_orientation": (bs, q), "body_velocity": (bs, v),
                   "body_angular_velocity": (bs, w), "body_angular_momentum": (bs, spin),
                   "body_velocity_change": (bs, np.zeros((n, 3))), "body_angular_velocity_change": (bs, np.zeros((n, 3))),
                   "sphere_position": (ss, sphere_pos)}
        for state in (states if states is not None else [self._initial_state()]):
            for name, (sl, values) in initial.items():
                _write(getattr(state, name), sl, values)
        self.shapes.extend(shapes)
        self.body_material_names.extend([material] * n)
        self.max_radius = max(self.max_radius, float(radii.max()))
        self.max_reach = max(self.max_reach, max(s.bounding_radius for s in shapes))
        self.max_body_spheres = max(self.max_body_spheres, int(counts.max()))
        self.min_radius = min(self.min_radius, float(radii.min()))
        self.multisphere |= bool((counts > 1).any())
        self.slot_of_id = np.concatenate([self.slot_of_id, np.arange(b0, b0 + n)])
        self._active_by_id = np.concatenate([self._active_by_id, np.ones(n, bool)])
        self.n_bodies += n
        self.n_slots += n
        self.n_sphere_slots += n_new_spheres
        self.n_live, self.n_live_spheres = self.n_slots, self.n_sphere_slots
        self.version += 1
        return ids

    def _initial_state(self) -> State:
        """The state the builder's bodies start from (copied by :meth:`state`)."""
        if self._initial is None:
            self._initial = State(self)
        return self._initial

    def remove_bodies(self, ids) -> None:
        """Mark bodies (by id) inactive: they leave the simulation at the next step."""
        ids = np.asarray(ids, dtype=np.int64).ravel()
        if ids.size == 0:
            return
        active = self.body_active.numpy()
        active[self.slot_of_id[ids]] = 0
        self.body_active.assign(active)
        self._active_by_id[ids] = False
        self.version += 1

    def active_mask(self) -> np.ndarray:
        """Which bodies (by id, shape (n_bodies,)) are still simulated."""
        return self._active_by_id.copy()

    def body_masses(self) -> np.ndarray:
        """Mass of every body by id [kg]."""
        return self.body_mass.numpy()[self.slot_of_id]

    def body_inertias(self) -> np.ndarray:
        """Principal moments of every body by id, body frame [kg m^2], shape (n_bodies, 3)."""
        return self.body_inertia.numpy()[self.slot_of_id]

    @property
    def n_spheres(self) -> int:
        """Sphere elements of the active bodies."""
        counts = self.body_sphere_count.numpy()[: self.n_live]
        return int(counts[self.body_active.numpy()[: self.n_live] == 1].sum())

    SLOT_FIELDS = ("body_mass", "body_inertia", "body_material", "body_sphere_start", "body_sphere_count",
                   "body_active", "body_id", "body_reach", "sphere_body", "sphere_offset", "sphere_radius")

    def clone_slots(self) -> dict:
        """A copy of the slot arrays and their bookkeeping (slots move when the contact search sorts them)."""
        out = {name: wp.clone(getattr(self, name)) for name in self.SLOT_FIELDS}
        out["_host"] = (self.n_bodies, self.n_slots, self.n_sphere_slots, self.n_live, self.n_live_spheres,
                        self.slot_of_id.copy(), self._active_by_id.copy(), len(self.shapes), self.version)
        return out

    def restore_slots(self, saved: dict) -> None:
        for name in self.SLOT_FIELDS:
            getattr(self, name).assign(saved[name])
        (self.n_bodies, self.n_slots, self.n_sphere_slots, self.n_live, self.n_live_spheres, slot_of_id, active,
         n_shapes, self.version) = saved["_host"]
        self.slot_of_id, self._active_by_id = slot_of_id.copy(), active.copy()
        del self.shapes[n_shapes:], self.body_material_names[n_shapes:]

    @property
    def body_array_length(self) -> int:
        """Length of every per-body-slot array (the body capacity, at least 1)."""
        return self._nb

    @property
    def sphere_array_length(self) -> int:
        """Length of every per-sphere-slot array (the sphere capacity, at least 1)."""
        return self._ns

    def slots_resorted(self, slot_of_id: np.ndarray, n_live: int, n_live_spheres: int) -> None:
        """Take the new slot of each id and the live slot counts after the contact search re-sorted the slots."""
        self.slot_of_id = slot_of_id
        self.n_live, self.n_live_spheres = n_live, n_live_spheres


def _write(array: wp.array, sl: slice, values):
    """array[sl] = values (a slice of slots), without a round trip of the whole array."""
    n = sl.stop - sl.start
    if n <= 0:
        return
    src = wp.array(np.asarray(values), dtype=array.dtype, device=array.device)
    wp.copy(array, src, dest_offset=sl.start, count=n)


BYTES_PER_SPHERE = 2048
"""An upper estimate of the memory one sphere slot takes with its body, neighbour and contact arrays [bytes]."""

BYTES_PER_TRIANGLE = 512
"""An upper estimate of the memory one wall triangle takes with its contact arrays [bytes]."""


def check_model_memory(n_spheres: int, n_triangles: int) -> None:
    """Raise :class:`~fjfsim.errors.UserError` before allocating a model whose arrays (:data:`BYTES_PER_SPHERE`,
    :data:`BYTES_PER_TRIANGLE`) would not fit in the memory this machine has available."""
    import psutil

    need = n_spheres * BYTES_PER_SPHERE + n_triangles * BYTES_PER_TRIANGLE
    free = psutil.virtual_memory().available
    if need > free:
        raise UserError(f"the model would need ~{need / 1e9:.3g} GB ({n_spheres} spheres, {n_triangles} wall triangles) "
                        f"and {free / 1e9:.3g} GB are available: lower scene.n_particles (or the mesh's detail)")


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

    def add_clump(self, shape: ClumpShape, material: str, position, orientation=(0, 0, 0, 1), velocity=(0, 0, 0),
                  angular_velocity=(0, 0, 0)) -> int:
        self.materials.index(material)
        self._clumps.append((shape, material, position, orientation, velocity, angular_velocity))
        return len(self._clumps) - 1

    def finalize(self, device="cpu", body_capacity: int | None = None, sphere_capacity: int | None = None) -> Model:
        nb = len(self._clumps)
        ns = sum(c[0].n_spheres for c in self._clumps)
        check_model_memory(max(ns, sphere_capacity or 0), sum(len(w.faces) for w in self.walls))
        model = Model(self.materials, self.walls, max(nb, body_capacity or 0), max(ns, sphere_capacity or 0), device)
        k = 0
        while k < nb:  # consecutive runs of one material keep the builder's order (ids follow add_clump)
            run = self._clumps[k:]
            end = next((m for m, c in enumerate(run) if c[1] != run[0][1]), len(run))
            group = run[:end]
            model.add_bodies(None, [c[0] for c in group], group[0][1], [c[2] for c in group], [c[3] for c in group],
                             [c[4] for c in group], [c[5] for c in group])
            k += end
        return model

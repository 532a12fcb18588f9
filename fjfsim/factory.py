"""Particle factory: inserts clumps into a region at a given rate, without overlaps, with sizes from a distribution."""

from __future__ import annotations

import math
from collections.abc import Mapping
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import ndtr, ndtri

from . import shapes
from .checks import ParameterError, check_range
from .rotations import random_quaternions, rotate


@dataclass(frozen=True)
class JujubeSizes:
    """Fruit length and width, each normal (mean, SD) and truncated at ``truncate_sd`` SDs [m].

    The paper's measured distribution (its Figure 1) is not available; the
    defaults used by the scenes are documented assumptions (see configs).
    A sampled width larger than its length is swapped so length >= width.

    Each fruit is the :func:`~fjfsim.shapes.jujube` spheroid of its length and
    width, or, with ``mesh_file`` (a closed STL/OBJ scan, metres), the clump
    fitted to that mesh (:func:`~fjfsim.shapes.from_mesh`, ``n_spheres``
    elements) scaled uniformly to the sampled length (the width then follows
    the scan's own aspect ratio).
    """

    length_mean_m: float
    length_sd_m: float
    width_mean_m: float
    width_sd_m: float
    truncate_sd: float = 2.0
    n_spheres: int = 5
    mesh_file: str | None = None

    def __post_init__(self):
        check_range("sizes.length_mean_m", self.length_mean_m, 0.0, 1.0, low_open=True)
        check_range("sizes.width_mean_m", self.width_mean_m, 0.0, 1.0, low_open=True)
        check_range("sizes.length_sd_m", self.length_sd_m, 0.0, 0.5 * self.length_mean_m)
        check_range("sizes.width_sd_m", self.width_sd_m, 0.0, 0.5 * self.width_mean_m)
        if self.truncate_sd == 0:  # read as "no truncation" in some codes; here it would be "no spread"
            raise ParameterError("sizes.truncate_sd = 0 would leave every fruit at the mean size; for fixed sizes "
                                 "set length_sd_m and width_sd_m to 0 (truncate_sd must lie in (0, 5])")
        check_range("sizes.truncate_sd", self.truncate_sd, 0.0, 5.0, low_open=True)
        if self.width_mean_m - self.truncate_sd * self.width_sd_m <= 0:
            raise ParameterError("sizes: the truncated width distribution reaches zero; lower width_sd_m or truncate_sd")
        if self.mesh_file is not None:
            template = self._mesh_template()
            object.__setattr__(self, "_template", (template, shapes.length_along_x(template)))

    def _mesh_template(self) -> shapes.ClumpShape:
        """The clump fitted to ``mesh_file``; a file that is missing, unreadable or not a closed mesh
        raises :class:`ParameterError` naming ``sizes.mesh_file``."""
        name = f"sizes.mesh_file = {self.mesh_file!r}"
        if not isinstance(self.mesh_file, (str, os.PathLike)) or not Path(self.mesh_file).is_file():
            raise ParameterError(f"{name}: not a file; give the path of a closed STL, OBJ or PLY mesh of a fruit")
        try:
            return shapes.from_mesh(Path(self.mesh_file), self.n_spheres, name="scan")
        except Exception as exc:  # noqa: BLE001 - whatever trimesh raises for a file it cannot read
            raise ParameterError(f"{name}: {exc}") from None

    def _draw(self, rng, mean, sd, n):
        """``n`` values of the normal (mean, sd) truncated at +-truncate_sd SDs, by inverse transform:
        z = Phi^-1(Phi(-t) + u (Phi(t) - Phi(-t))), u uniform in [0, 1) (one draw per value, any t > 0)."""
        if sd == 0:
            return np.full(n, mean)
        low = ndtr(-self.truncate_sd)
        return mean + sd * ndtri(low + rng.random(n) * (1.0 - 2.0 * low))

    def sample(self, rng: np.random.Generator, n: int = 1):
        """(lengths, widths) [m] of n fruit."""
        L = self._draw(rng, self.length_mean_m, self.length_sd_m, n)
        W = self._draw(rng, self.width_mean_m, self.width_sd_m, n)
        return np.maximum(L, W), np.minimum(L, W)

    def shape(self, length: float, width: float) -> shapes.ClumpShape:
        """The clump of a fruit of this length and width [m]."""
        if self.mesh_file is not None:
            template, template_length = self._template
            return shapes.scaled(template, length / template_length)
        return shapes.jujube(length, width, self.n_spheres)

    def template_shapes(self) -> list[shapes.ClumpShape]:
        """The mean fruit, then the four at the corners of the truncated (length, width) distribution: the
        shortest and thinnest (lightest), shortest and widest, longest and thinnest (most elongated), longest and
        widest (heaviest) (the time step's criterion,
        :func:`fjfsim.step_criterion.step_criterion`, takes the typical first and the worst of all)."""
        t = self.truncate_sd
        Ls = [self.length_mean_m + s * t * self.length_sd_m for s in (-1, 1)]
        Ws = [self.width_mean_m + s * t * self.width_sd_m for s in (-1, 1)]
        return [self.shape(self.length_mean_m, self.width_mean_m)] + [self.shape(max(L, W), min(L, W))
                                                                      for L in Ls for W in Ws]

    def extreme_radii(self) -> tuple[float, float]:
        """Smallest and largest sphere radius any sampled fruit can have [m] (sizes the time step and the grid)."""
        radii = [s.radii for s in self.template_shapes()]
        return float(min(r.min() for r in radii)), float(max(r.max() for r in radii))


SIZES_KEYS = ("length_mean_m", "length_sd_m", "width_mean_m", "width_sd_m", "truncate_sd", "n_spheres", "mesh_file")
"""The keys of a ``sizes`` config section (configs/sizes/*.yaml)."""


def sizes_from_config(section, name: str = "scene.sizes") -> JujubeSizes:
    """:class:`JujubeSizes` from a complete ``sizes`` config section, each value checked and named ``name.<key>``."""
    from .checks import check_count, check_keys

    if not isinstance(section, Mapping):
        raise ParameterError(f"{name} = {section!r} must be a mapping of {list(SIZES_KEYS)}")
    values = dict(section)
    check_keys(name, values, SIZES_KEYS)
    missing = [k for k in SIZES_KEYS if k not in values]
    if missing:
        raise ParameterError(f"{name} is missing {missing}")
    n_spheres = check_count(f"{name}.n_spheres", values.pop("n_spheres"), 1)
    mesh_file = values.pop("mesh_file")
    numbers = {k: check_range(f"{name}.{k}", v) for k, v in values.items()}  # each range: JujubeSizes
    return JujubeSizes(**numbers, n_spheres=n_spheres, mesh_file=mesh_file)


def read_sizes_file(path) -> dict:
    """A ``sizes/<name>.yaml`` of the user config folder read as data (no code, no anchors) and validated
    as a complete size distribution; :class:`ParameterError` names the file."""
    from .materials import read_yaml_data

    data = read_yaml_data(path, "sizes")
    try:
        sizes_from_config(data, "sizes")
    except ParameterError as exc:
        raise ParameterError(f"sizes file {path}: {exc}") from None
    return dict(data)


@dataclass
class CylinderRegion:
    """Vertical cylinder: centre (x, y) [m], radius [m], z from ``z_min`` to ``z_max`` [m]."""

    center_xy: tuple
    radius: float
    z_min: float
    z_max: float

    def sample(self, rng, n, margin):
        r = max(self.radius - margin, 0.0) * np.sqrt(rng.random(n))
        a = 2 * math.pi * rng.random(n)
        z = rng.uniform(self.z_min + margin, max(self.z_max - margin, self.z_min + margin), n)
        return np.column_stack([self.center_xy[0] + r * np.cos(a), self.center_xy[1] + r * np.sin(a), z])


@dataclass
class BoxRegion:
    """Axis-aligned box from ``lower`` to ``upper`` [m]."""

    lower: tuple
    upper: tuple

    def sample(self, rng, n, margin):
        lo = np.asarray(self.lower, float) + margin
        hi = np.maximum(np.asarray(self.upper, float) - margin, lo)
        return rng.uniform(lo, hi, (n, 3))


class Fill:
    """What the fills share: ``total`` clumps of ``sizes`` of ``material`` drawn from ``rng``, how many are
    ``inserted``, and ``max_attempts`` random placements per clump before a call gives up on it."""

    def __init__(self, sizes: JujubeSizes, total: int, material: str, rng, max_attempts: int = 50):
        self.sizes = sizes
        self.total = int(total)
        if self.total < 1:
            raise ValueError(f"factory.total = {total}: at least one body is needed")
        self.material = material
        self.rng = rng
        self.max_attempts = int(max_attempts)
        self.inserted = 0
        self.start_time = None  # [s] of the first call, where a rate counts from
        self._pending = []  # shapes drawn and not yet inserted
        self._pending_sizes = []  # their (length, width) [m]

    @property
    def done(self) -> bool:
        return self.inserted >= self.total

    def capacity(self):
        """Body and sphere slots a model needs for this factory."""
        return self.total, self.total * self.sizes.n_spheres

    def _due(self, sim) -> int:
        """Clumps due by ``sim.time`` at ``self.rate`` [1/s] from the first call (one at once), not yet inserted."""
        if self.start_time is None:
            self.start_time = sim.time
        return min(self.total, int(math.floor((sim.time - self.start_time) * self.rate)) + 1) - self.inserted

    def _next_shapes(self, n):
        while len(self._pending) < n:
            L, W = self.sizes.sample(self.rng, 1)
            self._pending.append(self.sizes.shape(L[0], W[0]))
            self._pending_sizes.append((float(L[0]), float(W[0])))
        return self._pending[:n]

    def _inserted_first(self, n: int) -> None:
        """The first ``n`` pending clumps are in the model now."""
        del self._pending[:n]
        del self._pending_sizes[:n]
        self.inserted += n

    def state(self) -> dict:
        """What the fill goes on from in a checkpoint (JSON-able): the clumps inserted, the rate's start time [s],
        the sizes drawn but not yet inserted [m] and the random generator's state, so that a run going on from a
        checkpoint taken during the fill inserts what the run straight through would."""
        return {"inserted": self.inserted, "start_time": self.start_time, "pending_sizes": list(self._pending_sizes),
                "rng": self.rng.bit_generator.state}

    def restore(self, state: dict) -> None:
        """Go on from :meth:`state` (the model holds the clumps inserted before it)."""
        self.inserted, self.start_time = int(state["inserted"]), state["start_time"]
        self._pending_sizes = [(float(L), float(W)) for L, W in state["pending_sizes"]]
        self._pending = [self.sizes.shape(L, W) for L, W in self._pending_sizes]
        self.rng.bit_generator.state = state["rng"]


class ParticleFactory(Fill):
    """Inserts ``total`` clumps into ``region`` at ``rate_per_s`` with random orientations.

    Each candidate gets a random position and orientation (from ``rng``) and is
    accepted only if none of its spheres overlaps a sphere already there (a
    k-d tree over the current spheres) or an earlier candidate; rejected
    candidates are retried up to ``max_attempts`` times per fruit, then the
    fruit waits for the next call.  ``sizes`` gives the shape of every fruit.
    """

    def __init__(self, sizes: JujubeSizes, region, rate_per_s: float, total: int, material: str, rng,
                 initial_velocity=(0.0, 0.0, 0.0), max_attempts: int = 50):
        super().__init__(sizes, total, material, rng, max_attempts)
        self.region = region
        self.rate = check_range("factory.rate_per_s", rate_per_s, 0.0, low_open=True)
        self.initial_velocity = np.asarray(initial_velocity, float)

    def update(self, sim) -> int:
        """Insert the clumps due by ``sim.time``; returns how many were inserted."""
        if self.done:
            return 0
        want = self._due(sim)
        if want <= 0:
            return 0
        n = place_without_overlap(sim, self._next_shapes(want), self.region, self.material, self.rng,
                                  self.max_attempts, self.initial_velocity)
        self._inserted_first(n)
        return n


def place_without_overlap(sim, shapes_to_place, region, material: str, rng, max_attempts: int = 50,
                          velocity=(0.0, 0.0, 0.0)) -> int:
    """Add clumps of ``shapes_to_place`` in that order at random positions in ``region`` with random orientations
    (from ``rng``), each only where none of its spheres overlaps a sphere already there (a k-d tree over the
    current spheres) or one placed before it; a clump not placed in ``max_attempts`` tries ends the call (the
    region is full for now). All move at ``velocity`` [m/s]. Returns how many were placed (a leading part)."""
    x, r, _ = sim.active_spheres()
    placed_x, placed_r = np.asarray(x, float).reshape(-1, 3), np.asarray(r, float)
    tree = cKDTree(placed_x) if len(placed_x) else None
    r_max_existing = float(placed_r.max()) if len(placed_r) else 0.0
    new_x, new_r = [], []
    accepted_shapes, positions, orientations = [], [], []
    for shape in shapes_to_place:
        bound = shape.bounding_radius
        for _ in range(int(max_attempts)):
            c = region.sample(rng, 1, bound)[0]
            q = random_quaternions(rng, 1)[0]
            xs = rotate(q, shape.offsets) + c
            if tree is not None:
                hits = tree.query_ball_point(xs, shape.radii + r_max_existing)
                if any(np.any(np.linalg.norm(placed_x[h] - x, axis=1) < r + placed_r[h])
                       for x, r, h in zip(xs, shape.radii, hits) if h):
                    continue
            if new_x:
                nx, nr = np.asarray(new_x), np.asarray(new_r)
                d = np.linalg.norm(nx[None] - xs[:, None], axis=-1)
                if np.any(d < shape.radii[:, None] + nr[None]):
                    continue
            new_x.extend(xs)
            new_r.extend(shape.radii)
            accepted_shapes.append(shape)
            positions.append(c)
            orientations.append(q)
            break
        else:
            break  # region full for now
    if accepted_shapes:
        n = len(accepted_shapes)
        sim.add_bodies(accepted_shapes, material, positions, orientations, np.tile(np.asarray(velocity, float), (n, 1)))
    return len(accepted_shapes)


class PlacedFill(Fill):
    """In-place insertion onto the pile (EDEM's static factory, LIGGGHTS' ``insert/pack``, a fill by hand): at
    up to ``rate_per_s`` clumps are laid, one by one, at random positions inside the circle of ``radius`` [m]
    about ``center_xy`` and random orientations (from ``rng``), each at the height where it would first touch
    what lies below it -- the spheres already there, or the floor ``floor_z`` [m] -- plus ``clearance`` [m], and
    only where what it would rest on has settled (laid at least ``settle_s`` [s] ago and slower than
    ``rest_speed`` [m/s]; else another position, up to ``max_attempts``, then it waits). So a fruit drops a
    clearance, then at most tips off the point it was laid on (:meth:`largest_drop`), not the height of a
    cylinder: soft fruit that a pour drives through each other can be filled.

    For each sphere i of a candidate (centre offset o_i after rotation, radius a_i) and each sphere j below it
    at horizontal distance d_ij < a_i + a_j, the centre's height must be at least
    z_j + sqrt((a_i + a_j)^2 - d_ij^2) - o_i,z (touching), and at least floor_z + a_i - o_i,z.
    """

    def __init__(self, sizes: JujubeSizes, center_xy, radius: float, floor_z: float, rate_per_s: float, total: int,
                 material: str, rng, clearance: float, max_z: float = math.inf, settle_s: float = 0.05,
                 rest_speed: float = 0.05, max_attempts: int = 50):
        super().__init__(sizes, total, material, rng, max_attempts)
        self.settle_s = check_range("scene.place_settle_s", settle_s, 0.0)
        self.rest_speed = check_range("scene.place_rest_speed_m_s", rest_speed, 0.0, low_open=True)
        self._laid_at: list[float] = []  # by body id of the fill (ids are handed out in order)
        self.center_xy = np.asarray(center_xy, float)
        self.radius = float(radius)
        self.floor_z = float(floor_z)
        self.rate = check_range("scene.place_rate_per_s", rate_per_s, 0.0, low_open=True)
        self.clearance = check_range("scene.place_clearance_m", clearance, 0.0)
        self.max_z = float(max_z)
        self.full = False  # a fruit laid on the pile would stick out above max_z

    def largest_drop(self) -> float:
        """The furthest a sphere falls after it is laid [m]: the clearance, then tipping off the point it was
        laid on, at most the longest fruit."""
        return self.clearance + self.sizes.length_mean_m + self.sizes.truncate_sd * self.sizes.length_sd_m

    def _lay(self, shape, q, xy, tree, old_x, old_r, old_settled, new_x, new_r, r_max):
        """(the centre height at which ``shape`` (orientation ``q``) at ``xy`` touches what is below it, its
        rotated offsets, whether what it touches has settled (the floor has))."""
        o = rotate(q, shape.offsets)
        p = o[:, :2] + xy
        z = self.floor_z + shape.radii - o[:, 2]
        settled = np.ones(len(z), bool)
        near = tree.query_ball_point(p, shape.radii + r_max) if tree is not None else [[]] * len(z)
        new_x, new_r = np.asarray(new_x, float).reshape(-1, 3), np.asarray(new_r, float)  # once, not per sphere
        for k, (pk, ak) in enumerate(zip(p, shape.radii)):
            # the spheres below (the pile's, then this call's new ones): the highest touching one holds it
            rows = np.asarray(near[k], dtype=int)
            xs = np.concatenate([old_x[rows], new_x])
            if not len(xs):
                continue
            d2 = (pk[0] - xs[:, 0]) ** 2 + (pk[1] - xs[:, 1]) ** 2
            reach = (ak + np.concatenate([old_r[rows], new_r])) ** 2
            touch = np.flatnonzero(d2 < reach)
            if not len(touch):
                continue
            height = xs[touch, 2] + np.sqrt(reach[touch] - d2[touch]) - o[k, 2]
            best = int(np.argmax(height))  # the first of equal heights, as a scan keeping strict maxima
            if height[best] > z[k]:
                row = touch[best]
                z[k], settled[k] = height[best], bool(old_settled[rows[row]]) if row < len(rows) else False
        k = int(np.argmax(z))
        return float(z[k]) + self.clearance, o, bool(settled[k])

    def update(self, sim) -> int:
        """Lay the clumps due by ``sim.time`` onto the pile; returns how many were laid."""
        if self.done or self.full:
            return 0
        want = self._due(sim)
        if want <= 0:
            return 0
        x, r, ids = sim.active_spheres()
        old_x, old_r = np.asarray(x, float).reshape(-1, 3), np.asarray(r, float)
        speed = np.linalg.norm(sim.body("velocity"), axis=1) if sim.model.n_bodies else np.zeros(0)
        laid = np.full(sim.model.n_bodies, -math.inf)
        laid[len(laid) - len(self._laid_at):] = self._laid_at  # the fill's bodies are the last ids
        settled_body = (speed < self.rest_speed) & (sim.time - laid >= self.settle_s)
        old_settled = settled_body[ids] if len(ids) else np.zeros(0, bool)
        tree = cKDTree(old_x[:, :2]) if len(old_x) else None
        r_max = float(max(old_r.max() if len(old_r) else 0.0, self.sizes.extreme_radii()[1]))
        new_x, new_r, placed, positions, orientations = [], [], [], [], []
        for shape in self._next_shapes(want):
            bound = shape.bounding_radius
            for _ in range(self.max_attempts):
                ring = max(self.radius - bound, 0.0) * math.sqrt(self.rng.random())
                angle = 2.0 * math.pi * self.rng.random()
                xy = self.center_xy + ring * np.array([math.cos(angle), math.sin(angle)])
                q = random_quaternions(self.rng, 1)[0]
                z, o, settled = self._lay(shape, q, xy, tree, old_x, old_r, old_settled, new_x, new_r, r_max)
                if settled:
                    break
            else:
                break  # nowhere settled to lay it now: at the next call
            if z + bound > self.max_z:
                self.full = True
                break
            c = np.array([xy[0], xy[1], z])
            new_x.extend(o + c)
            new_r.extend(shape.radii)
            placed.append(shape)
            positions.append(c)
            orientations.append(q)
        if placed:
            sim.add_bodies(placed, self.material, positions, orientations)
            self._inserted_first(len(placed))
            self._laid_at += [sim.time] * len(placed)
        return len(placed)

    def state(self) -> dict:
        """:meth:`Fill.state`, and when each clump was laid [s] and whether the cylinder is full."""
        return {**super().state(), "laid_at": list(self._laid_at), "full": self.full}

    def restore(self, state: dict) -> None:
        super().restore(state)
        self._laid_at, self.full = [float(t) for t in state["laid_at"]], bool(state["full"])


def jujube_column(builder, n: int, rng: np.random.Generator, sizes: JujubeSizes, side_m: float = 0.3,
                  spacing_m: float = 0.036, material: str = "fjf", wall_material: str = "steel") -> float:
    """Add to ``builder`` a box ``side_m`` [m] wide of ``wall_material`` and ``n`` jujube clumps of ``material`` on a
    square lattice of ``spacing_m`` [m] above its floor, sizes from ``sizes`` and orientations uniform, drawn from
    ``rng``: the column of clumps that settles into a bed in the time-step studies (docs/physics.md, "Time step").
    Returns the lattice's height [m] (its layers and two spacings)."""
    import trimesh

    from .model import Wall

    per = int(side_m / spacing_m)
    height = spacing_m * (n // (per * per) + 2)
    box = trimesh.creation.box(extents=(side_m, side_m, height + 0.2))
    box.apply_translation((0, 0, 0.5 * (height + 0.2)))
    builder.add_wall(Wall.from_trimesh("box", box, wall_material))
    lengths, widths = sizes.sample(rng, n)
    quats = random_quaternions(rng, n)
    for k in range(n):
        ix, iy, iz = k % per, (k // per) % per, k // (per * per)
        c = np.array([(ix + 0.5) * spacing_m - side_m / 2, (iy + 0.5) * spacing_m - side_m / 2, (iz + 0.5) * spacing_m])
        builder.add_clump(sizes.shape(lengths[k], widths[k]), material, c, orientation=quats[k])
    return height

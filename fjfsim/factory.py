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

    def extreme_radii(self) -> tuple[float, float]:
        """Smallest and largest sphere radius any sampled fruit can have [m] (sizes the time step and the grid)."""
        t = self.truncate_sd
        Ls = [self.length_mean_m + s * t * self.length_sd_m for s in (-1, 1)]
        Ws = [self.width_mean_m + s * t * self.width_sd_m for s in (-1, 1)]
        radii = [self.shape(max(L, W), min(L, W)).radii for L in Ls for W in Ws]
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


class ParticleFactory:
    """Inserts ``total`` clumps into ``region`` at ``rate_per_s`` with random orientations.

    Each candidate gets a random position and orientation (from ``rng``) and is
    accepted only if none of its spheres overlaps a sphere already there (a
    k-d tree over the current spheres) or an earlier candidate; rejected
    candidates are retried up to ``max_attempts`` times per fruit, then the
    fruit waits for the next call.  ``sizes`` gives the shape of every fruit.
    """

    def __init__(self, sizes: JujubeSizes, region, rate_per_s: float, total: int, material: str, rng,
                 initial_velocity=(0.0, 0.0, 0.0), max_attempts: int = 50):
        self.sizes = sizes
        self.region = region
        self.rate = check_range("factory.rate_per_s", rate_per_s, 0.0, low_open=True)
        self.total = int(total)
        if self.total < 1:
            raise ValueError(f"factory.total = {total}: at least one body is needed")
        self.material = material
        self.rng = rng
        self.initial_velocity = np.asarray(initial_velocity, float)
        self.max_attempts = int(max_attempts)
        self.inserted = 0
        self.start_time = None
        self._pending = []

    @property
    def done(self) -> bool:
        return self.inserted >= self.total

    def capacity(self):
        """Body and sphere slots a model needs for this factory."""
        return self.total, self.total * self.sizes.n_spheres

    def _next_shapes(self, n):
        while len(self._pending) < n:
            L, W = self.sizes.sample(self.rng, 1)
            self._pending.append(self.sizes.shape(L[0], W[0]))
        return self._pending[:n]

    def update(self, sim) -> int:
        """Insert the clumps due by ``sim.time``; returns how many were inserted."""
        if self.done:
            return 0
        if self.start_time is None:
            self.start_time = sim.time
        due = min(self.total, int(math.floor((sim.time - self.start_time) * self.rate)) + 1)
        want = due - self.inserted
        if want <= 0:
            return 0
        x, r, _ = sim.active_spheres()
        placed_x, placed_r = np.asarray(x, float).reshape(-1, 3), np.asarray(r, float)
        tree = cKDTree(placed_x) if len(placed_x) else None
        r_max_existing = float(placed_r.max()) if len(placed_r) else 0.0
        new_x, new_r = [], []
        accepted_shapes, positions, orientations = [], [], []
        for shape in self._next_shapes(want):
            bound = shape.bounding_radius
            for _ in range(self.max_attempts):
                c = self.region.sample(self.rng, 1, bound)[0]
                q = random_quaternions(self.rng, 1)[0]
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
                break  # region full for now; try again at the next call
        if accepted_shapes:
            n = len(accepted_shapes)
            sim.add_bodies(accepted_shapes, self.material, positions, orientations, np.tile(self.initial_velocity, (n, 1)))
            del self._pending[:n]
            self.inserted += n
        return len(accepted_shapes)

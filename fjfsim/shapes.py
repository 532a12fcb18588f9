"""Rigid multisphere clump shapes.

A :class:`ClumpShape` is expressed in its *body frame*: origin at the centre of
mass, axes along the principal axes of inertia.  Mass and inertia come from the
true shape (an ellipsoid, a mesh, a sphere), not from summing the overlapping
sphere elements, which would count the overlaps twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import check_range


@dataclass(frozen=True)
class ClumpShape:
    """Sphere elements and mass properties of one rigid particle.

    offsets [m], shape (n, 3): sphere centres in the body frame.
    radii [m], shape (n,).
    volume [m^3]; inertia_per_density [m^5], shape (3,): principal moments of
    inertia divided by density (multiply by density for kg m^2).
    """

    name: str
    offsets: np.ndarray
    radii: np.ndarray
    volume: float
    inertia_per_density: np.ndarray

    def mass(self, density: float) -> float:
        """m = rho V [kg]."""
        return density * self.volume

    def inertia(self, density: float) -> np.ndarray:
        """Principal moments [kg m^2]."""
        return density * self.inertia_per_density

    @property
    def n_spheres(self) -> int:
        return len(self.radii)

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest origin-centred sphere holding every element [m]."""
        return float(np.max(np.linalg.norm(self.offsets, axis=1) + self.radii))


def sphere(radius: float) -> ClumpShape:
    """A single sphere: V = 4/3 pi R^3, I = 2/5 m R^2."""
    r = check_range("radius", radius, 0.0, low_open=True)
    v = 4.0 / 3.0 * math.pi * r**3
    return ClumpShape("sphere", np.zeros((1, 3)), np.array([r]), v, np.full(3, 0.4 * v * r * r))


def _prolate_inscribed_radius(x: np.ndarray, a: float, b: float) -> np.ndarray:
    """Radius of the largest sphere centred at (x, 0, 0) inside the spheroid x^2/a^2 + (y^2+z^2)/b^2 <= 1, a >= b."""
    x = np.abs(x)
    c2 = a * a - b * b
    inner = x <= a - b * b / a
    r = np.where(inner, b * np.sqrt(np.clip(1.0 - x * x / max(c2, 1e-300), 0.0, None)), a - x)
    return r


def jujube(length: float, width: float, n_spheres: int = 5) -> ClumpShape:
    """A jujube fruit as a prolate spheroid of the given length and width [m].

    The fruit is the spheroid with semi-axes a = length/2 along body x and
    b = width/2 across.  ``n_spheres`` sphere elements sit evenly spaced on the
    long axis between x = +-(a - b^2/a); each has the radius of the largest
    sphere inscribed in the spheroid at its centre,

        r(x) = b sqrt(1 - x^2 / (a^2 - b^2)),

    so the end spheres have the tip's radius of curvature b^2/a and reach the
    tips, and the middle one (odd n) touches the equator.  Mass and inertia are
    the spheroid's: V = 4/3 pi a b^2, I_x = 2/5 m b^2, I_y = I_z = m (a^2 + b^2) / 5.
    A fruit with length < 1.02 width is treated as a single sphere of diameter
    ``width`` elements-wise (spheroid mass properties are kept).
    """
    L = check_range("length", length, 0.0, low_open=True)
    W = check_range("width", width, 0.0, low_open=True)
    if L < W:
        raise ValueError(f"jujube length {L:g} m must be >= width {W:g} m (the long axis is the length)")
    if int(n_spheres) < 1:
        raise ValueError(f"n_spheres = {n_spheres} must be >= 1")
    a, b = 0.5 * L, 0.5 * W
    x_end = a - b * b / a
    if n_spheres == 1 or L < 1.02 * W:
        xs = np.zeros(1)
    else:
        xs = np.linspace(-x_end, x_end, int(n_spheres))
    radii = _prolate_inscribed_radius(xs, a, b)
    offsets = np.zeros((len(xs), 3))
    offsets[:, 0] = xs
    v = 4.0 / 3.0 * math.pi * a * b * b
    inertia = np.array([0.4 * v * b * b, 0.2 * v * (a * a + b * b), 0.2 * v * (a * a + b * b)])
    return ClumpShape("jujube", offsets, radii, v, inertia)


def mesh_mass_properties(vertices: np.ndarray, faces: np.ndarray):
    """Volume [m^3], centre of mass [m] and inertia tensor per unit density [m^5] of a closed triangle mesh.

    Exact for the polyhedron: the solid is split into signed tetrahedra
    (origin, v0, v1, v2) and their canonical second moments are summed
    (divergence theorem), so the result is independent of the origin.
    """
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    det = np.einsum("ij,ij->i", v0, np.cross(v1, v2))  # 6 x signed tetra volume
    volume = det.sum() / 6.0
    if volume <= 0.0:
        raise ValueError("mesh encloses no positive volume (is it closed and outward-oriented?)")
    com = (det[:, None] * (v0 + v1 + v2)).sum(axis=0) / (24.0 * volume)
    # Second moment S = int x x^T dV over each tetra with vertex 0 at the origin:
    # S = det/120 * (sum_i v_i v_i^T + (sum_i v_i)(sum_i v_i)^T)
    s = v0 + v1 + v2
    S = (
        np.einsum("i,ij,ik->jk", det, v0, v0)
        + np.einsum("i,ij,ik->jk", det, v1, v1)
        + np.einsum("i,ij,ik->jk", det, v2, v2)
        + np.einsum("i,ij,ik->jk", det, s, s)
    ) / 120.0
    S -= volume * np.outer(com, com)  # about the centre of mass
    inertia = np.trace(S) * np.eye(3) - S
    return float(volume), com, inertia


def from_mesh(mesh, n_spheres: int = 5, name: str = "mesh") -> ClumpShape:
    """A clump fitted to a closed triangle mesh (e.g. a 3D scan), in metres.

    ``mesh`` is a :class:`trimesh.Trimesh` or a path to an STL/OBJ/PLY file.
    Volume and inertia are integrated exactly over the mesh
    (:func:`mesh_mass_properties`).  In the principal frame, ``n_spheres``
    elements are placed on the long axis (smallest principal moment); each
    radius is the distance from its centre to the mesh surface (inscribed), and
    the two end centres are where the element reaches furthest towards each
    tip (max of x + r(x), min of x - r(x)), so the clump spans the fruit.
    """
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        mesh = trimesh.load(str(mesh), force="mesh")
    if not mesh.is_watertight:
        raise ValueError("the fruit mesh must be closed (watertight) to give its volume and inertia")
    verts = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    volume, com, inertia = mesh_mass_properties(verts, faces)
    moments, axes = np.linalg.eigh(inertia)  # ascending: axes[:,0] is the long axis
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    body = trimesh.Trimesh((verts - com) @ axes, faces, process=False)
    xs_all = body.vertices[:, 0]
    xs = np.linspace(xs_all.min(), xs_all.max(), 201)[1:-1]
    probe = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    r = trimesh.proximity.signed_distance(body, probe)  # positive inside
    inside = r > 0
    if not inside.any():
        raise ValueError("no point of the mesh's long axis lies inside the mesh")
    xs, r = xs[inside], r[inside]
    if n_spheres == 1:
        centres = np.array([xs[np.argmax(r)]])
    else:
        x_hi, x_lo = xs[np.argmax(xs + r)], xs[np.argmin(xs - r)]
        centres = np.linspace(x_lo, x_hi, int(n_spheres))
    probe = np.column_stack([centres, np.zeros_like(centres), np.zeros_like(centres)])
    radii = trimesh.proximity.signed_distance(body, probe)
    offsets = probe
    return ClumpShape(name, offsets, np.asarray(radii, dtype=float), volume, moments.copy())


def scaled(shape: ClumpShape, factor: float, name: str | None = None) -> ClumpShape:
    """The same clump ``factor`` times larger: lengths x s, volume x s^3, inertia per density x s^5."""
    s = check_range("scale", factor, 0.0, low_open=True)
    return ClumpShape(name or shape.name, shape.offsets * s, shape.radii * s, shape.volume * s**3, shape.inertia_per_density * s**5)


def length_along_x(shape: ClumpShape) -> float:
    """Extent of the sphere elements along the body's long (x) axis [m]."""
    x = shape.offsets[:, 0]
    return float((x + shape.radii).max() - (x - shape.radii).min())


def from_spheres(offsets, radii, name: str = "clump", grid: int = 96) -> ClumpShape:
    """A clump whose true shape is the union of the given spheres (offsets [m], radii [m]).

    Non-overlapping spheres: exact sums (parallel-axis theorem).  Overlapping
    spheres: mass properties of the union by midpoint integration on a
    ``grid``^3 lattice over the bounding box (relative error ~1/grid).
    The result is re-centred on the centre of mass and rotated to principal axes.
    """
    offsets = np.asarray(offsets, dtype=float).reshape(-1, 3)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    d = np.linalg.norm(offsets[:, None] - offsets[None], axis=-1) + np.eye(len(radii)) * 1e9
    if np.all(d >= radii[:, None] + radii[None]):
        vols = 4.0 / 3.0 * math.pi * radii**3
        volume = vols.sum()
        com = (vols[:, None] * offsets).sum(0) / volume
        rel = offsets - com
        inertia = np.zeros((3, 3))
        for v, r, p in zip(vols, radii, rel):
            inertia += 0.4 * v * r * r * np.eye(3) + v * (p @ p * np.eye(3) - np.outer(p, p))
    else:
        lo = (offsets - radii[:, None]).min(0)
        hi = (offsets + radii[:, None]).max(0)
        h = (hi - lo) / grid
        axes = [lo[k] + h[k] * (np.arange(grid) + 0.5) for k in range(3)]
        X, Y, Z = np.meshgrid(*axes, indexing="ij")
        pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
        inside = np.zeros(len(pts), dtype=bool)
        for p, r in zip(offsets, radii):
            inside |= ((pts - p) ** 2).sum(1) <= r * r
        pts = pts[inside]
        dv = float(np.prod(h))
        volume = dv * len(pts)
        com = pts.mean(0)
        rel = pts - com
        S = dv * rel.T @ rel
        inertia = np.trace(S) * np.eye(3) - S
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return ClumpShape(name, (offsets - com) @ axes, radii.copy(), float(volume), moments)

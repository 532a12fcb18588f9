"""Synthetic rough heaps of spheres whose true flank angle is known, for testing the angle-of-repose
measurement (:mod:`fjfsim.measure.repose`) on realistic outlines without a DEM run.

A heap is a dense layer of spheres (radius uniform in ``radius_range_m``, 8-12 mm: the fruit's
sphere elements), each as high as it fits under a rough surface
``z = trend(rho) + roughness(rho, phi)`` in the vertical plane through the heap axis. The
roughness is a Gaussian-filtered random profile in rho (SD ``roughness_m``, filter width
``correlation_m``: bumps about one fruit wide), one per quarter of the heap (sectors around the
+x, +y, -x and -y axes, blended smoothly between them), so that the four flanks of the views at
0 and 90 deg are independent. Inside a sector the surface does not depend on the azimuth, so its
silhouette is ``max over rho >= |u|`` of the sector's profile: a shift-invariant operation, which
keeps the trend's angle with a constant offset. The defaults give an outline of 4.1 mm RMS
roughness about its fitted line (the issue's DEM heaps: 4 mm).

That the silhouette keeps the trend's angle is checked, not assumed: ``tools/repose_fit_rules.py``
fits the true band (the columns where the trend lies between the cut heights) of many heaps.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

SECTORS = 4
"""Independent roughness profiles around the heap: one per flank of the views at 0 and 90 deg."""

DEFAULT_ROUGHNESS_M = 0.0065
"""SD of the surface roughness profile [m]: an outline of 4.1 mm RMS about its fitted line."""

_PROFILE_STEP_M = 0.0005  # grid of the roughness profiles [m]


def cone(angle_deg: float, base_radius_m: float):
    """The trend of a cone on the floor z = 0: ``z(rho) = (base_radius - rho) tan(angle)`` [m]."""
    slope = np.tan(np.radians(angle_deg))
    return lambda rho: slope * (base_radius_m - rho)


def dome(height_m: float, base_radius_m: float, power: float = 3.0):
    """The trend of a dome: ``z(rho) = height (1 - (rho / base_radius)^power)`` [m], flat at the
    crest and steepest at the foot (power 2: a paraboloid)."""
    return lambda rho: height_m * (1.0 - (np.asarray(rho) / base_radius_m) ** power)


def rough_heap(
    seed: int,
    trend,
    rho_max_m: float,
    roughness_m: float = DEFAULT_ROUGHNESS_M,
    correlation_m: float = 0.004,
    radius_range_m=(0.008, 0.012),
    ring_spacing_m: float = 0.003,
    arc_spacing_m: float = 0.004,
):
    """Sphere centres [m], shape (M, 3), and radii [m], shape (M,), of a rough heap on the floor
    z = 0 (module docstring), seeded by ``seed``.

    Args:
        trend: the smooth surface, ``trend(rho)`` [m] for an array of radii rho [m].
        rho_max_m: spheres stand on rings of radius up to this [m].
        roughness_m: SD of the surface's roughness profile [m].
        correlation_m: SD of the Gaussian filter of that profile [m].
        radius_range_m: (low, high) of the uniform sphere radii [m].
        ring_spacing_m, arc_spacing_m: distance between rings, and between spheres along a ring
            [m]; small enough that neighbouring spheres overlap and the layer follows the surface.
    """
    rng = np.random.default_rng(seed)
    grid = np.arange(0.0, rho_max_m + 0.05, _PROFILE_STEP_M)
    profiles = gaussian_filter1d(rng.normal(size=(SECTORS, grid.size)), correlation_m / _PROFILE_STEP_M, axis=1)
    profiles *= roughness_m / profiles.std(axis=1, keepdims=True)

    rings = np.arange(ring_spacing_m / 2, rho_max_m, ring_spacing_m)
    rings = rings + rng.uniform(-0.5, 0.5, rings.size) * ring_spacing_m
    per_ring = np.maximum(1, np.ceil(2 * np.pi * rings / arc_spacing_m).astype(int))
    rho = np.repeat(rings, per_ring)
    rank = np.arange(rho.size) - np.repeat(np.cumsum(per_ring) - per_ring, per_ring)
    phase = np.repeat(rng.uniform(size=rings.size), per_ring)
    phi = 2 * np.pi * (rank + phase) / np.repeat(per_ring, per_ring)
    radius = rng.uniform(*radius_range_m, rho.size)

    # Sector weights: 1 within 0.6 half-widths of a sector's axis, a cosine blend to 0 at 1.4.
    half = np.pi / SECTORS
    offset = np.abs(np.angle(np.exp(1j * (phi[:, None] - 2 * half * np.arange(SECTORS)))))
    weight = 0.5 * (1 + np.cos(np.pi * np.clip((offset / half - 0.6) / 0.8, 0.0, 1.0)))
    weight /= weight.sum(axis=1, keepdims=True)

    # Highest centre under the surface in the radial plane: min over t of surface(rho + t) - cap(t).
    t = np.linspace(-1.0, 1.0, 21)[None, :] * radius[:, None]
    rho_t = np.abs(rho[:, None] + t)
    roughness = sum(weight[:, [k]] * np.interp(rho_t, grid, profiles[k]) for k in range(SECTORS))
    cap = np.sqrt(np.maximum(radius[:, None] ** 2 - t**2, 0.0))
    centre_z = np.min(trend(rho_t) + roughness - cap, axis=1)
    above_floor = centre_z + radius > 0.0
    centres = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), centre_z])
    return centres[above_floor], radius[above_floor]


def smooth_elliptic_cone(semi_axes_m, height_m: float, radius_m: float = 0.01, spacing_m: float = 0.003):
    """Sphere centres [m], shape (M, 3), and radii [m], shape (M,), of a smooth elliptic cone on the
    floor: apex (0, 0, ``height_m``), base the ellipse of semi-axes ``semi_axes_m`` = (a, b) along x
    and y [m]. Spheres of ``radius_m`` touch the surface from inside, ``spacing_m`` apart along its
    rulings and around it, so their envelope is the cone.

    Seen from the azimuth alpha the cone's silhouette is the triangle of the apex and the base's
    extent across the view, half-width ``w = sqrt(a^2 sin^2 alpha + b^2 cos^2 alpha)``: both flanks
    at ``atan(height / w)``.
    """
    a, b = semi_axes_m
    slant = np.hypot(max(a, b), height_m)
    rows = []
    for s in np.arange(spacing_m / slant, 1.0, spacing_m / slant):  # fraction of the way to the base
        count = max(8, int(np.ceil(2 * np.pi * s * max(a, b) / spacing_m)))
        phi = 2 * np.pi * np.arange(count) / count
        point = np.column_stack([s * a * np.cos(phi), s * b * np.sin(phi), np.full(count, height_m * (1 - s))])
        # outward normal: along the ruling (a cos, b sin, -h) x around it (-a sin, b cos, 0)
        normal = np.column_stack([height_m * b * np.cos(phi), height_m * a * np.sin(phi), np.full(count, a * b)])
        rows.append(point - radius_m * normal / np.linalg.norm(normal, axis=1, keepdims=True))
    centres = np.vstack(rows)
    centres = centres[centres[:, 2] + radius_m > 0.0]
    return centres, np.full(centres.shape[0], radius_m)


RIM_HEAP_HEIGHT_M = 0.153
"""Apex of :func:`heap_with_rim_fruit`'s cone [m]: its foot 6 mm above a toe cut of 0.2 H."""
RIM_FOOT_RADIUS_M = 0.201
"""Radius [m] inside which :func:`heap_with_rim_fruit`'s flank spheres stand; rim fruit lie beyond."""
RIM_FRUIT_RADIUS_RANGE_M = (0.008, 0.012)


def heap_with_rim_fruit(
    seed: int,
    angle_deg: float = 30.0,
    height_m: float = RIM_HEAP_HEIGHT_M,
    foot_radius_m: float = RIM_FOOT_RADIUS_M,
    disc_radius_m: float = 0.225,
    fruit_radius_range_m=RIM_FRUIT_RADIUS_RANGE_M,
):
    """A rough cone (:func:`rough_heap`, apex ``height_m``) cut off at ``foot_radius_m``, where its
    flank ends about a fruit above the disc, and a ring of fruit lying on the disc between the
    foot and the disc edge (``disc_radius_m``), as a heap that has spread to the edge of its
    support. With the defaults the foot is 36 mm high, 6 mm above a toe cut of 0.2 H, and the
    ring's fruit (tops at 16-24 mm) lie wholly below it. Returns centres (M, 3) and radii (M,) [m].
    """
    trend = cone(angle_deg, height_m / np.tan(np.radians(angle_deg)))
    centres, radii = rough_heap(seed, trend, foot_radius_m)
    rng = np.random.default_rng(10_000 + seed)
    ring_radius = disc_radius_m - fruit_radius_range_m[1]
    phi = np.cumsum(rng.uniform(0.018, 0.030, int(2 * np.pi * ring_radius / 0.018) + 1)) / ring_radius
    phi = phi[phi < 2 * np.pi]
    fruit_radii = rng.uniform(*fruit_radius_range_m, phi.size)
    rho = disc_radius_m - fruit_radii * rng.uniform(0.3, 1.0, phi.size)  # partly over the edge
    ring = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), fruit_radii])
    return np.vstack([centres, ring]), np.concatenate([radii, fruit_radii])

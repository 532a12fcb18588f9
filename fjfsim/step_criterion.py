"""The time step a scene's clumps need: their smallest effective mass at a contact point and the Hertz
stiffness at the scene's largest approach speed (docs/physics.md, "Time step").

The Rayleigh step sees a sphere's shear wave, not a clump's rotation. A force of direction u at a point p
(from the centre of mass, body frame of principal axes, moments I) accelerates the point along u as a mass

    1/m*(p, u) = 1/m + (p x u) . I^-1 (p x u)

would. For a normal force (u = n, p = c_s + a_s n on sphere s of centre c_s and radius a_s) p x n = c_s x n;
for a tangential one (u in the tangent plane) the whole arm p counts: a lone sphere rolls with m* = 2/7 m.
:func:`smallest_effective_masses` takes the smallest of each over the template's surface (points of its
spheres not inside another of its spheres) and every direction. Two bodies in contact: 1/m* = 1/m*_a + 1/m*_b;
a wall has no inverse mass.

At the largest approach speed v a Hertz contact of effective mass m* reaches
delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5), where it is stiffest: k_n = 2 E* sqrt(R* delta_max),
k_t = 8 G* sqrt(R* delta_max). Leapfrog on a damped spring of rate omega = sqrt(k/m*) and damping ratio zeta is
stable for dt < 2 (sqrt(1 + zeta^2) - zeta) / omega: the stable limit is the smallest of that over the normal
and tangential springs of every contact class (particle-particle, particle-wall): the lone contact's limit. In
a bed (``bed``: scenes whose bodies pile up) a body bears several contacts at once, and their springs act on the
same light modes (``BED_STEP_FACTOR``): the limit is half the lone contact's. The accuracy measure is the
Hertz contact time t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) in steps, t_c / dt.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .checks import ParameterError
from .contact import damping_ratio, hertz_contact_duration, hertz_max_overlap
from .materials import MaterialTable, effective_shear, effective_young
from .shapes import ClumpShape

SURFACE_DIRECTIONS = 2000
"""Points per sphere (a Fibonacci lattice of normals) over which the smallest effective mass is taken."""

BED_STEP_FACTOR = 0.5
"""The stable limit of bodies in a bed, as a fraction of the lone contact's: the highest mode of a chain of bodies whose
every contact is as stiff as the lone one, omega = 2 omega_lone. Measured (docs/physics.md, "The clumps' own
limit"): the default heap's pour, whose lone-contact limit is 0.63 x Rayleigh, blows up at 0.44, 0.45 and 0.5 and
completes at 0.40 and 0.42; a chain of the lone contacts' normal springs alone (Gershgorin) would allow 0.46."""

MAX_OVERLAP_FRACTION = 0.5
"""A Hertz overlap at the largest approach speed beyond this fraction of the smaller radius is refused."""


SOFT_FRUIT_ADVICE_FRACTION = 0.8
"""A blow-up by overlap is put down to softness where the step criterion's Hertz overlap of some body of the scene
at its largest approach speed reaches this fraction of ``solver.max_overlap_fraction``."""


def soft_body_advice(time_step_report: dict | None, max_overlap_fraction: float) -> str | None:
    """For a run stopped by an overlap deeper than ``max_overlap_fraction``: where the step criterion's figures
    (``time_step_report``, :meth:`fjfsim.step_criterion.StepCriterion.summary`) put the deepest Hertz overlap of a
    contact class at the scene's largest approach speed near that limit, say that the bodies are too soft for that
    speed (a smaller step does not help) and what moves it; else None. Which body: the class's template (0 the
    typical body; for fruit 1-4 the size distribution's corners as :meth:`fjfsim.factory.JujubeSizes.template_shapes`
    lists them)."""
    classes = (time_step_report or {}).get("classes") or []
    if not classes:
        return None
    worst = max(classes, key=lambda c: c["overlap_fraction"])
    if worst["overlap_fraction"] < SOFT_FRUIT_ADVICE_FRACTION * max_overlap_fraction:
        return None
    body = "the typical body" if worst["shape"] == 0 else f"body template {worst['shape']} (a corner of the sizes)"
    return (f"The step criterion's Hertz estimate puts {body}'s {worst['name']} contact at "
            f"{worst['overlap_fraction']:.2f} of its smallest sphere radius ({1e3 * worst['radius_m']:.3g} mm) at the "
            f"scene's largest approach speed {time_step_report['approach_speed_m_s']:.3g} m/s: the bodies are too soft "
            "for that speed, and a smaller step will not help. Raise the shear modulus, lower the speed (e.g. "
            "scene.fill=place for a heap), or narrow the size distribution (scene.sizes)")


def inverse_effective_mass(mass: float, inertia, arm, direction) -> np.ndarray:
    """1/m* = 1/m + (p x u) . I^-1 (p x u) [1/kg] of a force along ``direction`` u at ``arm`` p [m]
    (body frame, principal moments ``inertia`` [kg m^2]); arm and direction (3,) or (n, 3)."""
    c = np.cross(np.asarray(arm, float), np.asarray(direction, float))
    return 1.0 / mass + (c * c / np.asarray(inertia, float)).sum(-1)


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (the golden-angle spiral), shape (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    s = np.sqrt(1.0 - z * z)
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def smallest_effective_masses(shape: ClumpShape, density: float, n_directions: int = SURFACE_DIRECTIONS):
    """(m*_n, m*_t) [kg]: the smallest effective mass of the clump for a normal force and for a tangential one,
    over the points of its spheres' surfaces that lie outside its other spheres and, for m*_t, over every
    tangential direction there (the largest eigenvalue of the 2x2 form (p x t_i) . I^-1 (p x t_j))."""
    mass, inertia = shape.mass(density), shape.inertia(density)
    normals = fibonacci_directions(n_directions)
    # an orthonormal tangent pair of each normal
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normals, t1)
    inv_n, inv_t = 1.0 / mass, 1.0 / mass
    for s, (centre, radius) in enumerate(zip(shape.offsets, shape.radii)):
        p = centre + radius * normals
        others = [j for j in range(shape.n_spheres) if j != s]
        if others:
            d = np.linalg.norm(p[:, None, :] - shape.offsets[others][None], axis=-1)
            exposed = np.all(d >= shape.radii[others][None] * (1.0 - 1e-9), axis=1)
        else:
            exposed = np.ones(len(p), bool)
        if not exposed.any():
            continue
        p, n, a, b = p[exposed], normals[exposed], t1[exposed], t2[exposed]
        inv_n = max(inv_n, float(inverse_effective_mass(mass, inertia, p, n).max()))
        ca, cb = np.cross(p, a), np.cross(p, b)
        aa, bb, ab = ((ca * ca) / inertia).sum(1), ((cb * cb) / inertia).sum(1), ((ca * cb) / inertia).sum(1)
        largest = 0.5 * (aa + bb) + np.sqrt(0.25 * (aa - bb) ** 2 + ab * ab)
        inv_t = max(inv_t, 1.0 / mass + float(largest.max()))
    return 1.0 / inv_n, 1.0 / inv_t


def stable_step(stiffness: float, mass_eff: float, zeta: float) -> float:
    """dt_max = 2 (sqrt(1 + zeta^2) - zeta) / sqrt(k / m*) [s]: leapfrog's limit on a damped spring."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / math.sqrt(stiffness / mass_eff)


@dataclass(frozen=True)
class ContactClass:
    """One kind of contact at the largest approach speed: who touches whom, its effective radius [m] and masses
    [kg] (normal, tangential), the Hertz overlap [m] and its fraction of the smaller radius, the contact
    time [s] and the stable step [s]."""

    name: str
    shape: int  # index of the template in the shapes given (0: the scene's typical body)
    radius_m: float
    radius_eff_m: float
    mass_eff_normal_kg: float
    mass_eff_tangential_kg: float
    overlap_m: float
    overlap_fraction: float
    contact_time_s: float
    stable_step_s: float


@dataclass(frozen=True)
class StepCriterion:
    """What the clumps need at ``approach_speed_m_s``: the stable limit [s] (``lone_contact_step_s``, the smallest
    over the contact classes of every template, times :data:`BED_STEP_FACTOR` where the bodies form a ``bed``), the
    shortest Hertz contact time [s] (the typical template's), and each class."""

    approach_speed_m_s: float
    stable_step_s: float
    contact_time_s: float
    classes: tuple
    lone_contact_step_s: float
    bed: bool

    def steps_per_contact(self, dt: float) -> float:
        """t_c / dt: the shortest Hertz contact time in steps of ``dt``."""
        return self.contact_time_s / dt

    def worst_overlap(self) -> ContactClass:
        """The deepest overlap, relative to the smallest radius, of the typical body (the first template): the
        extreme templates meet head-on at the largest speed too rarely to refuse a run for (the run's own
        overlap check stops one that does pass through)."""
        return max((c for c in self.classes if c.shape == 0), key=lambda c: c.overlap_fraction)

    def summary(self, dt: float) -> dict:
        """JSON-able figures at the step ``dt`` (results.json's ``time_step_criterion``)."""
        return {"approach_speed_m_s": self.approach_speed_m_s, "stable_step_s": self.stable_step_s,
                "lone_contact_step_s": self.lone_contact_step_s, "bed": self.bed,
                "contact_time_s": self.contact_time_s, "steps_per_contact": self.steps_per_contact(dt),
                "fraction_of_stable_step": dt / self.stable_step_s,
                "classes": [asdict(c) for c in self.classes]}


def step_criterion(shapes, materials: MaterialTable, particle_material: str, partners, approach_speed: float,
                   n_directions: int = SURFACE_DIRECTIONS, bed: bool = False) -> StepCriterion:
    """The criterion for bodies of ``shapes`` (the typical template first, then the extreme ones a scene inserts)
    made of ``particle_material`` at ``approach_speed`` [m/s], touching ``partners``: ``particle_material`` itself
    (two such bodies) and the materials of walls; ``bed``: the bodies pile up (the limit :data:`BED_STEP_FACTOR` x
    the lone contact's)."""
    v = float(approach_speed)
    if not (v > 0.0 and math.isfinite(v)):
        raise ParameterError(f"the largest approach speed {approach_speed!r} m/s must be positive")
    mat = materials.materials[materials.index(particle_material)]
    partners = list(dict.fromkeys(partners))
    if not partners:
        raise ValueError("the step criterion needs at least one contact partner")
    classes = []
    for k, shape in enumerate(shapes):  # each template against its own kind and the walls: its smallest sphere, its masses
        m_n, m_t = smallest_effective_masses(shape, mat.density, n_directions)
        r_min = float(shape.radii.min())
        for other in partners:
            body = other == particle_material  # two such bodies at their smallest spheres; a wall does not move
            r_eff, mn, mt = (0.5 * r_min, 0.5 * m_n, 0.5 * m_t) if body else (r_min, m_n, m_t)
            b = materials.materials[materials.index(other)]
            e_eff, g_eff = effective_young(mat, b), effective_shear(mat, b)
            zeta = math.sqrt(5.0 / 6.0) * damping_ratio(materials.pair(particle_material, other).restitution)
            overlap = hertz_max_overlap(e_eff, r_eff, mn, v)
            a = math.sqrt(r_eff * overlap)
            dt = min(stable_step(2.0 * e_eff * a, mn, zeta), stable_step(8.0 * g_eff * a, mt, zeta))
            classes.append(ContactClass(f"{particle_material}-{other}", k, r_min, r_eff, mn, mt, overlap,
                                        overlap / r_min, float(hertz_contact_duration(e_eff, r_eff, mn, v)), dt))
    lone = min(c.stable_step_s for c in classes)
    return StepCriterion(v, lone * (BED_STEP_FACTOR if bed else 1.0),
                         min(c.contact_time_s for c in classes if c.shape == 0), tuple(classes), lone, bool(bed))

"""Verification: a normal impact, compared with Hertz theory.

``target=wall``: one FJF body hits a steel plate (the plane z = 0) at
``impact_speed_m_s``; ``target=sphere``: two identical FJF bodies approach
head-on with relative speed ``impact_speed_m_s``.  Gravity is off.
``particle=sphere`` (one sphere of radius ``radius_m``) or ``particle=triplet`` (a clump of three spheres
of radius ``radius_m`` in a flat triangle, landing flat: three contacts at once).

Writes ``restitution_measured`` (separation over approach normal speed, once the contact's last impulse,
which may fall in the step after the surfaces part, is applied),
``contact_duration_s`` (first to last instant with overlap, interpolated between
steps), ``max_overlap_m``, and the Hertz values of the elastic case for comparison (``theory``: each
observable's reference, its equation and a note where it is not expected to match).
A body still in contact at the time limit (20 Hertz contact times) (an attraction, e.g. the cohesion
extension) gives ``restitution_measured = 0`` and ``stuck: true``.
"""

from __future__ import annotations

import numpy as np

from fjfsim import shapes
from fjfsim.contact import hertz_contact_duration, hertz_max_overlap
from fjfsim.checks import check_range
from fjfsim.materials import effective_young
from fjfsim.model import ModelBuilder, Wall
from fjfsim.scenes import Scene, SceneResult

from ._geometry import plate


def flat_triplet(radius: float) -> shapes.ClumpShape:
    """Three touching-free spheres of one radius in a triangle, in the body's x-y plane (normal along body z)."""
    d = 1.2 * radius  # centre-to-centroid distance; centres 2.08 r apart
    ang = np.radians([90.0, 210.0, 330.0])
    offsets = np.column_stack([d * np.cos(ang), d * np.sin(ang), np.zeros(3)])
    shape = shapes.from_spheres(offsets, [radius] * 3, name="triplet")
    # principal moments ascend, so the triangle's normal (largest moment) is body z
    assert np.allclose(shape.offsets[:, 2], 0.0, atol=1e-9 * radius)
    return shape


APPROACH_PER_STEP = 0.1
"""Most approach per time step, as a fraction of the radius: the material's step (a fraction of Rayleigh's) is
shortened for a fast impact (> ~6 m/s for the fruit), which would otherwise cross the contact in a few steps."""


class ImpactScene(Scene):
    name = "impact"
    observables = {"restitution_measured": "-", "contact_duration_s": "s", "max_overlap_m": "m"}
    main_observable = "restitution_measured"
    conditions = {"impact_speed_m_s": (0.05, 5.0)}  # drop heights of 0.1 mm to 1.3 m
    forms_beds = False  # one body meets a wall or one other body: the lone contact's step limit

    def validate(self):
        p = self.params
        if p["target"] not in ("wall", "sphere"):
            raise ValueError(f"scene.target = {p.get('target')!r}: choose 'wall' or 'sphere'")
        if p["particle"] not in ("sphere", "triplet"):
            raise ValueError(f"scene.particle = {p.get('particle')!r}: choose 'sphere' or 'triplet'")
        speed_limit = min(100.0, self.context.max_speed_m_s)  # a faster body is a blow-up at once
        speed = check_range("scene.impact_speed_m_s", p["impact_speed_m_s"], 0.0, 100.0, low_open=True)
        if speed > speed_limit:
            raise ValueError(f"scene.impact_speed_m_s = {speed:g} is faster than solver.max_speed_m_s = "
                             f"{self.context.max_speed_m_s:g}, beyond which a run stops as blown up: raise "
                             "solver.max_speed_m_s to simulate it")
        self.wall_material()
        check_range("scene.radius_m", p["radius_m"], 0.0, 1.0, low_open=True)
        check_range("scene.gap_fraction", p["gap_fraction"], 0.0, 1.0, low_open=True)

    def particle_shapes(self):
        r = float(self.params["radius_m"])
        return [shapes.sphere(r) if self.params["particle"] == "sphere" else flat_triplet(r)]

    def max_approach_speed(self):
        return float(self.params["impact_speed_m_s"]), "scene.impact_speed_m_s"

    def contact_partners(self):
        return [self.wall_material() if self.params["target"] == "wall" else self.particle_material]

    def max_sim_time_s(self) -> float:
        """20 Hertz contact times and the approach over the gap (the run's own limit) [s]."""
        p, materials = self.params, self.context.materials
        r, speed = float(p["radius_m"]), float(p["impact_speed_m_s"])
        shape = shapes.sphere(r) if p["particle"] == "sphere" else flat_triplet(r)
        fjf = materials.materials[materials.index("fjf")]
        other = materials.materials[materials.index(self.contact_partners()[0])]
        mass_eff = shape.mass(fjf.density) * (1.0 if p["target"] == "wall" else 0.5)
        t_hertz = hertz_contact_duration(effective_young(fjf, other), r if p["target"] == "wall" else 0.5 * r,
                                         mass_eff / shape.n_spheres, speed)
        return 20 * (t_hertz + float(p["gap_fraction"]) * r / speed)

    def run(self) -> SceneResult:
        p, ctx = self.params, self.context
        target = p["target"]
        speed = float(p["impact_speed_m_s"])
        r = float(p["radius_m"])
        shape = self.particle_shapes()[0]
        gap = float(p["gap_fraction"]) * r
        b = ModelBuilder(ctx.materials)
        if target == "wall":
            b.add_wall(Wall.from_trimesh("plate", plate(20 * r, 20 * r), self.wall_material()))
            b.add_clump(shape, "fjf", (0.0, 0.0, r + gap), velocity=(0.0, 0.0, -speed))
        else:
            b.add_clump(shape, "fjf", (0.0, 0.0, -(r + 0.5 * gap)), velocity=(0.0, 0.0, 0.5 * speed))
            b.add_clump(shape, "fjf", (0.0, 0.0, r + 0.5 * gap), velocity=(0.0, 0.0, -0.5 * speed))
        sim = ctx.make_simulation(b, gravity=(0.0, 0.0, 0.0))
        sim.dt = min(sim.dt, APPROACH_PER_STEP * r / speed)  # sized for the speed too: a fast impact is resolved
        fjf = ctx.materials.materials[ctx.materials.index("fjf")]
        other = ctx.materials.materials[ctx.materials.index(self.wall_material() if target == "wall" else "fjf")]
        mass = shape.mass(fjf.density)
        mass_eff = mass if target == "wall" else 0.5 * mass
        radius_eff = r if target == "wall" else 0.5 * r
        young_eff = effective_young(fjf, other)
        t_hertz = hertz_contact_duration(young_eff, radius_eff, mass_eff / shape.n_spheres, speed)

        def gap_and_speed():
            z = sim.body("position")[:, 2].astype(float)
            vz = sim.body("velocity")[:, 2].astype(float)
            if target == "wall":
                return z[0] - r, -vz[0]
            return (z[1] - z[0]) - 2 * r, vz[0] - vz[1]

        times, overlaps = [], []
        max_steps = int(20 * (t_hertz + gap / speed) / sim.dt) + 100
        approach = speed
        separation = None
        for _ in range(max_steps):
            sim.step()
            ctx.record(sim)
            g, vn = gap_and_speed()
            times.append(sim.time)
            overlaps.append(-g)
            # apart at two positions in a row: the kick between them held the contact's last partial impulse
            if len(overlaps) > 2 and overlaps[-1] < 0 and overlaps[-2] < 0 and max(overlaps) > 0 and vn < 0:
                separation = -vn
                break
        # held by an attraction (a cohesion extension): still in contact at 20 contact times, where a
        # repulsive contact has long separated
        stuck = separation is None and max(overlaps) > 0 and overlaps[-1] > 0
        complete = separation is not None or stuck
        t = np.asarray(times)
        d = np.asarray(overlaps)
        measurement = {
            "target": target,
            "particle": p["particle"],
            "impact_speed_m_s": speed,
            "time_step_s": sim.dt,
            "hertz_contact_duration_s": t_hertz,
            "hertz_max_overlap_m": hertz_max_overlap(young_eff, radius_eff, mass_eff / shape.n_spheres, speed),
        }
        e = ctx.materials.pair("fjf", self.wall_material() if target == "wall" else "fjf").restitution
        elastic = f"elastic Hertz (e = 1): the damped contact (e = {e:.4g}) is not expected to match it"
        measurement["theory"] = {
            "restitution_measured": {"value": e, "equation": "the pair's restitution, which its damping is set to give"},
            "contact_duration_s": {"value": t_hertz, "equation": "2.87 (m*^2 / (R* E*^2 v))^(1/5)", "note": elastic},
            "max_overlap_m": {"value": measurement["hertz_max_overlap_m"],
                              "equation": "(15 m* v^2 / (16 E* sqrt(R*)))^(2/5)", "note": elastic},
        }
        if stuck:
            measurement.update(restitution_measured=0.0, stuck=True, max_overlap_m=float(d.max()))
        elif complete:
            inside = np.flatnonzero(d > 0)
            i0, i1 = inside[0], inside[-1]
            t_in = t[i0 - 1] + (t[i0] - t[i0 - 1]) * (-d[i0 - 1]) / (d[i0] - d[i0 - 1])
            t_out = t[i1] + (t[i1 + 1] - t[i1]) * d[i1] / (d[i1] - d[i1 + 1])
            measurement.update(
                restitution_measured=separation / approach,
                contact_duration_s=float(t_out - t_in),
                max_overlap_m=float(d.max()),
                steps_in_contact=int(len(inside)),
            )
        return SceneResult(measurement, sim, complete=complete,
                           error=None if complete else "the bodies did not separate within the time limit")

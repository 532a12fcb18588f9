"""Verification: the static friction threshold on an inclined steel plane.

A flat three-sphere FJF clump (it cannot roll) lies on a steel plate tilted by
``incline_deg``.  Below atan(mu_s) it must stay; above, it slides with
a = g (sin theta - mu_s cos theta).  Writes ``slid`` (moved more than
``slide_threshold_m`` along the slope in ``duration_s``), ``drift_m`` and
``acceleration_m_s2`` (fitted over the second half of the run) and its ``theory``.
"""

from __future__ import annotations

import numpy as np

from fjfsim.model import ModelBuilder, Wall
from fjfsim.scenes import SceneResult

from ._geometry import fit_acceleration, inclined_plate
from ._plate import InclinedPlateScene
from .impact import flat_triplet


class InclineScene(InclinedPlateScene):
    name = "incline"
    observables = {"acceleration_m_s2": "m/s^2", "drift_m": "m"}
    main_observable = "acceleration_m_s2"
    summary_keys = ("slid",)
    conditions = {"incline_deg": (5.0, 45.0)}

    def run(self) -> SceneResult:
        p, ctx = self.params, self.context
        theta = float(p["incline_deg"])
        r = float(p["radius_m"])
        duration = float(p["duration_s"])
        mesh, q, downhill, normal = inclined_plate(theta, 4.0)
        b = ModelBuilder(ctx.materials)
        b.add_wall(Wall.from_trimesh("incline", mesh, self.wall_material(), orientation=q))
        start = -1.5 * downhill + r * normal
        b.add_clump(flat_triplet(r), "fjf", start, orientation=q)
        sim = ctx.make_simulation(b)
        times, along = [], []
        every = max(1, int(round(0.002 / sim.dt)))
        n = int(round(duration / sim.dt))
        for k in range(n):
            sim.step()
            if (k + 1) % every == 0:
                ctx.record(sim, fraction_done=(k + 1) * sim.dt / duration, phase=self.name)
                times.append(sim.time)
                along.append(float((sim.body("position")[0] - start) @ downhill))
        t, s = np.asarray(times), np.asarray(along)
        half = t >= 0.5 * duration
        drift = float(s[-1])
        mu = ctx.materials.pair("fjf", "steel").static_friction
        slides = np.tan(np.radians(theta)) > mu
        expected = 9.81 * (np.sin(np.radians(theta)) - mu * np.cos(np.radians(theta))) if slides else 0.0
        measurement = {
            "theory": {"acceleration_m_s2": {
                "value": float(expected),
                "equation": "g (sin theta - mu_s cos theta)" if slides else None,
                "note": (f"above atan(mu_s) = {np.degrees(np.arctan(mu)):.4g} deg it slides" if slides else
                         f"below atan(mu_s) = {np.degrees(np.arctan(mu)):.4g} deg the clump stays")}},
            "incline_deg": theta,
            "drift_m": drift,
            "slid": bool(abs(drift) > float(p["slide_threshold_m"])),
            "acceleration_m_s2": fit_acceleration(t[half], s[half]),
            "time_step_s": sim.dt,
        }
        return SceneResult(measurement, sim)

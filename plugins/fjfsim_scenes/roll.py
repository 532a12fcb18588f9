"""Verification: a sphere rolling on a steel incline against constant rolling friction.

Rolling without slip with the EDEM type-A torque mu_r F_n R gives

    m a = m g sin(theta) - F_t,   I alpha = F_t R - mu_r m g cos(theta) R,   a = alpha R
    =>  a = g (sin theta - mu_r cos theta) / (1 + I / (m R^2)) = 5/7 g (sin theta - mu_r cos theta).

The sphere starts rolling downhill at ``initial_speed_m_s``.  Writes
``acceleration_m_s2`` along the slope (fitted while it moves), ``distance_m``
travelled, ``stopped``, and the acceleration's ``theory``.
"""

from __future__ import annotations

import numpy as np

from fjfsim import shapes
from fjfsim.checks import check_range
from fjfsim.model import ModelBuilder, Wall
from fjfsim.scenes import SceneResult

from ._geometry import fit_acceleration, inclined_plate
from ._plate import InclinedPlateScene


class RollScene(InclinedPlateScene):
    name = "roll"
    observables = {"acceleration_m_s2": "m/s^2", "distance_m": "m"}
    main_observable = "acceleration_m_s2"
    summary_keys = ("stopped",)
    conditions = {"incline_deg": (0.0, 10.0), "initial_speed_m_s": (0.0, 1.0)}

    def validate(self):
        super().validate()
        check_range("scene.initial_speed_m_s", self.params["initial_speed_m_s"], 0.0, 20.0)

    def run(self) -> SceneResult:
        p, ctx = self.params, self.context
        theta = float(p["incline_deg"])
        v0 = float(p["initial_speed_m_s"])
        r = float(p["radius_m"])
        duration = float(p["duration_s"])
        mesh, q, downhill, normal = inclined_plate(theta, 6.0)
        axis = np.cross(normal, downhill)  # rolling downhill spins about normal x downhill
        b = ModelBuilder(ctx.materials)
        b.add_wall(Wall.from_trimesh("incline", mesh, self.wall_material(), orientation=q))
        start = -2.5 * downhill + r * normal
        b.add_clump(shapes.sphere(r), "fjf", start, velocity=v0 * downhill, angular_velocity=(v0 / r) * axis)
        sim = ctx.make_simulation(b)
        times, along, speed = [], [], []
        every = max(1, int(round(0.002 / sim.dt)))
        for k in range(int(round(duration / sim.dt))):
            sim.step()
            if (k + 1) % every == 0:
                ctx.record(sim, fraction_done=(k + 1) * sim.dt / duration, phase=self.name)
                times.append(sim.time)
                along.append(float((sim.body("position")[0] - start) @ downhill))
                speed.append(float(sim.body("velocity")[0] @ downhill))
        t, s, v = np.asarray(times), np.asarray(along), np.asarray(speed)
        moving = v > 0.2 * max(v0, 1e-3) if v0 > 0 else t > 0.1
        moving &= t > 0.05
        stopped = bool(v0 > 0 and v[-1] < 1e-3 * max(v0, 1.0))
        mu_r = ctx.materials.pair("fjf", "steel").rolling_friction
        rolling = 5.0 / 7.0 * 9.81 * (np.sin(np.radians(theta)) - mu_r * np.cos(np.radians(theta)))
        held = v0 == 0 and rolling <= 0  # at rest, the rolling torque holds it
        measurement = {
            "theory": {"acceleration_m_s2": {
                "value": 0.0 if held else float(rolling),
                "equation": None if held else "5/7 g (sin theta - mu_r cos theta)",
                "note": f"rolling without slip against the torque mu_r F_n R (mu_r = {mu_r:.4g})"}},
            "incline_deg": theta,
            "initial_speed_m_s": v0,
            "acceleration_m_s2": fit_acceleration(t[moving], s[moving]) if moving.sum() > 5 else 0.0,
            "distance_m": float(s.max()),
            "stopped": stopped,
            "time_step_s": sim.dt,
        }
        return SceneResult(measurement, sim)

"""The base of the verification scenes in which one body moves on an inclined steel plate for a fixed time."""

from __future__ import annotations

from fjfsim.checks import check_range
from fjfsim.scenes import Scene


class InclinedPlateScene(Scene):
    """One body on a plate tilted by ``scene.incline_deg`` for exactly ``scene.duration_s``: the settings both such
    scenes check, and their simulated time (known in advance)."""

    forms_beds = False  # one body alone: the step criterion's lone-contact limit

    def validate(self):
        p = self.params
        check_range("scene.incline_deg", p["incline_deg"], 0.0, 60.0)
        self.wall_material()
        check_range("scene.radius_m", p["radius_m"], 0.0, 1.0, low_open=True)
        check_range("scene.duration_s", p["duration_s"], 0.0, 100.0, low_open=True)

    def sim_time_estimate(self):
        return float(self.params["duration_s"])  # it runs for exactly this long

    def max_sim_time_s(self) -> float:
        return float(self.params["duration_s"])

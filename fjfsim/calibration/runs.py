"""Run bookkeeping shared by the strategies: designs run through the simulator, verifications,
simulation counts, errors that carry the phases run so far, and checks made before any simulation."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import asdict

import numpy as np

from fjfsim.calibration.analysis import ResponseSurface, actual_coefficients, fit_response_surface, screening_anova
from fjfsim.calibration.design import FactorSpace
from fjfsim.calibration.simulator import Simulator
from fjfsim.calibration.target import Target, verify
from fjfsim.checks import check_count
from fjfsim.io.jsonable import json_ready
from fjfsim.runs.batch import Observable
from fjfsim.runs.errors import CalibrationError
from fjfsim.runs.material_paths import material_at


class TargetUnreachable(CalibrationError):
    """The target lies outside what the factor region gives; ``reachable`` is that interval."""

    def __init__(self, message: str, reachable: tuple[float, float], partial: dict | None = None):
        super().__init__(message, partial)
        self.reachable = tuple(float(v) for v in reachable)


def count_setting(name: str, value, minimum: int) -> int:
    """A whole-number setting >= ``minimum`` (CalibrationError naming it otherwise)."""
    return check_count(name, value, minimum, CalibrationError)


def check_design_fits(design: np.ndarray, labels: Sequence[str], what: str, screening: Sequence[str] | None = None):
    """Dry-run the analysis on a random response so a design with too few runs (or aliased terms)
    fails with the analysis library's own message, before simulating it."""
    response = 30.0 + np.random.default_rng(0).standard_normal(len(design))
    try:
        if screening is None:
            fit_response_surface(design, response, labels)
        else:
            screening_anova(design, response, labels, screening)
    except ValueError as exc:
        raise CalibrationError(f"{what}: {exc}") from None


class Tally:
    """Simulation counts of one strategy run on a simulator whose batch may be shared; per
    observable (a fidelity, a measurement) too."""

    def __init__(self, simulator: Simulator):
        self.simulator = simulator
        self.keys0 = set(simulator.used_keys)
        self.new0, self.hits0, self.failed0 = simulator.new_simulations, simulator.store_hits, len(simulator.failures)
        self.by_observable: dict[str, set[str]] = {}

    def note(self, observable: str, keys) -> None:
        """Record the simulation keys a call for ``observable`` used."""
        self.by_observable.setdefault(observable, set()).update(str(k) for k in np.ravel(keys))

    def counts(self) -> dict:
        s = self.simulator
        out = {
            "used": len(s.used_keys - self.keys0),
            "new": s.new_simulations - self.new0,
            "from_store": s.store_hits - self.hits0,
            "failed": len(s.failures) - self.failed0,
        }
        if len(self.by_observable) > 1:
            out["by_observable"] = {name: len(keys) for name, keys in self.by_observable.items()}
        return out

    def final_counts(self) -> dict:
        """:meth:`counts` with ``simulation_wall_s`` where there is a store (a store query: once, at the end)."""
        out = self.counts()
        wall = self.simulation_wall_s()
        if wall is not None:
            out["simulation_wall_s"] = wall
        return out

    def simulation_wall_s(self) -> float | None:
        """Summed wall time [s] of the simulations used, as each recorded it (``wall_time_s`` in the store: new ones
        and those from earlier runs alike), or None without a store. A calibration resumed from its store took at
        least this / n_jobs on its cores, whatever the last invocation's own wall time."""
        store = getattr(self.simulator.batch, "store", None)
        if store is None:
            return None
        rows = store.get_many(sorted(self.simulator.used_keys - self.keys0)).values()
        return float(sum(float((r.results or {}).get("wall_time_s") or 0.0) for r in rows if r.ok))

    def failures(self) -> list[dict]:
        return [asdict(f) for f in self.simulator.failures[self.failed0:]]


def run_design(simulator: Simulator, tally: Tally, paths, actual: np.ndarray, replicates: int,
               observable: str | None = None, seed_offset: int = 0) -> dict:
    """Run a design (rows of actual factor values) with ``replicates`` seeds each: responses and their means."""
    result = simulator.evaluate(paths, actual, replicates, observable, seed_offset)
    tally.note(simulator.observable(observable).label, result["keys"])
    responses = result["responses"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all replicates of a run failed: NaN mean
        mean = np.nanmean(responses, axis=1)
    return {"actual": actual, "seeds": result["seeds"], "responses": responses, "mean": mean,
            "failed_runs": [int(i) for i in np.flatnonzero(np.isnan(mean))]}


def verify_at(simulator: Simulator, tally: Tally, paths, point: np.ndarray, seeds: int, target: Target,
              observable: str | None = None, predicted: float | None = None) -> dict:
    """Run (or read back) ``seeds`` seeds at one point and state its verification (:func:`fjfsim.calibration.target.verify`)."""
    run = simulator.evaluate(paths, point[None, :], seeds, observable)
    tally.note(simulator.observable(observable).label, run["keys"])
    values = run["responses"][0]
    if np.count_nonzero(np.isfinite(values)) < 2:
        raise CalibrationError(f"verification failed: only {np.count_nonzero(np.isfinite(values))} of {seeds} runs at "
                               f"the optimum completed ({[f.error for f in run['failures']]})")
    return {"seeds": run["seeds"][0], **verify(values, target), "predicted": predicted,
            "time_step_s": time_step_of(simulator, run["keys"][0])}


def time_step_of(simulator: Simulator, keys) -> float | None:
    """The time step [s] the runs of ``keys`` used (their results' ``time_step_s``), if they report it."""
    steps = {r.get("time_step_s") for r in simulator.batch.results(keys).values()} - {None}
    return float(next(iter(steps))) if len(steps) == 1 else None


def surface_dict(surface: ResponseSurface, space: FactorSpace | None = None) -> dict:
    out = {"terms": list(surface.term_names), "coefficients_coded": surface.coded_coefficients,
           "anova": surface.anova, "summary": surface.summary}
    if space is not None:
        out["coefficients_actual"] = actual_coefficients(surface, space)
    return out


def observable_dict(obs: Observable) -> dict:
    return {"scene": obs.scene, "key": obs.key, "scene_params": dict(obs.scene_params), "name": obs.label}


def finish(result: dict, simulator: Simulator, tally: Tally, paths, optimum: np.ndarray) -> dict:
    """The common tail of a result: calibrated material, time step, counts, failures; JSON-ready."""
    result["material"] = material_at(simulator.base_material, paths, optimum)
    result["rayleigh_fraction"] = simulator.rayleigh_fraction
    result["simulations"] = tally.final_counts()
    result["failures"] = tally.failures()
    return json_ready(result)


def partial(result: dict, tally: Tally) -> dict:
    """What a stopped strategy hands back: the result so far with its counts."""
    return json_ready(result | {"simulations": tally.final_counts(), "failures": tally.failures()})

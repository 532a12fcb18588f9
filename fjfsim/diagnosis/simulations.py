"""Simulations of model variants at measured conditions, through the calibration simulator and its store.

A *variant* is the base model (``None``) or a candidate extension; a *condition* is a scene with its
full parameter set (the scene's config updated with the measurement's overrides). Every run goes
through :class:`fjfsim.calibration.simulator.Simulator` (dedup by spec and seed in the
:class:`~fjfsim.calibration.store.ResultStore`, a crash retried once, failures as NaN), one
simulator per (variant, condition, observable) sharing one process pool and one store: runs are
reused across candidates, folds, observables of one run and later diagnoses of the same conditions.
The base model is run as a one-point design at its own value of one material entry, so its runs are
exactly those of the plain base material (and of any candidate at its neutral value: the diagnosis
takes those from the base).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from fjfsim.calibration.simulator import Observable, Simulator, get_path, local_executor
from fjfsim.calibration.store import ResultStore

from .candidates import Candidate


def condition_key(scene: str, params: dict, observable: str) -> str:
    return f"{scene}|{json.dumps(params, sort_keys=True, default=str)}|{observable}"


def _first_number_path(material: dict, prefix: str = "") -> str:
    for key, value in material.items():
        if isinstance(value, dict):
            found = _first_number_path(value, f"{prefix}{key}.")
            if found:
                return found
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            return f"{prefix}{key}"
    return ""


class ConditionRunner:
    """Responses of the base model and of candidate variants at conditions (see the module docstring)."""

    def __init__(self, base_material: dict, store: ResultStore, *, n_jobs: int = 2, base_seed: int = 0,
                 rayleigh_fraction: float = 0.11, solver: dict | None = None, device: str = "cpu",
                 output_dir: str | Path = "outputs/diagnosis/simulations", run_fn=None):
        self.base_material = copy.deepcopy(dict(base_material))
        self.store = store
        self.options = dict(store=store, run_fn=run_fn, output_dir=output_dir, base_seed=int(base_seed),
                            rayleigh_fraction=float(rayleigh_fraction), solver=dict(solver or {}), device=device)
        self.n_jobs = int(n_jobs)
        self._executor = None
        self._simulators: dict = {}
        self._keys: set[str] = set()
        self._sessions: list[dict] = []
        self._identity = _first_number_path(self.base_material)
        if not self._identity:
            raise ValueError("the base material has no numeric entry")

    @property
    def executor(self):
        if self._executor is None:
            self._executor = local_executor(self.n_jobs)
        return self._executor

    def close(self) -> None:
        for sim in self._simulators.values():
            sim.close()
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _simulator(self, candidate: Candidate | None, scene: str, params: dict, observable: str) -> Simulator:
        key = (None if candidate is None else candidate.name, condition_key(scene, params, observable))
        if key not in self._simulators:
            base = self.base_material if candidate is None else candidate.material(
                self.base_material, candidate.parameter.default)
            obs = Observable(scene, observable, dict(params), name=observable)
            self._simulators[key] = Simulator(base, obs, executor=self.executor, n_jobs=max(self.n_jobs, 1),
                                              **self.options)
        return self._simulators[key]

    def responses(self, candidate: Candidate | None, values, scene: str, params: dict, observable: str,
                  replicates: int) -> dict:
        """{"responses": (n_values, replicates) array, NaN where a run failed twice, "keys", "failures"}.

        ``values`` are the candidate's fitted-parameter values (ignored for the base model: one point)."""
        sim = self._simulator(candidate, scene, params, observable)
        if candidate is None:
            factors, matrix = [self._identity], [[get_path(self.base_material, self._identity)]]
        else:
            factors, matrix = [candidate.path], np.asarray(values, float).reshape(-1, 1)
        out = sim.evaluate(factors, matrix, replicates=int(replicates))
        keys = {str(k) for k in np.ravel(out["keys"])}
        self._keys |= keys
        for session in self._sessions:
            session["keys"] |= keys
        return out

    def results(self, keys) -> dict:
        """Stored results dicts by simulation key (every measurement a run made, not only the one asked for)."""
        rows = self.store.get_many(list(np.ravel(keys)))
        return {k: r.results for k, r in rows.items() if r.ok}

    def session(self) -> dict:
        """Start counting one diagnosis' simulations (pass the returned dict to :meth:`counts`)."""
        session = {"keys": set(), "new": self._total("new_simulations"), "from_store": self._total("store_hits")}
        self._sessions.append(session)
        return session

    def counts(self, session: dict | None = None) -> dict:
        """Distinct simulations asked for, run now (new), reused (run earlier by this runner or found in
        the result store; ``from_store``: store look-ups that hit) and failed twice: since ``session``
        began, or over the runner's life."""
        keys = self._keys if session is None else session["keys"]
        failed = {f.key for s in self._simulators.values() for f in s.failures}
        new = self._total("new_simulations") - (session or {}).get("new", 0)
        return {"distinct": len(keys), "new": new, "reused": max(len(keys) - new, 0),
                "from_store": self._total("store_hits") - (session or {}).get("from_store", 0),
                "failed": len(failed & keys)}

    def end(self, session: dict) -> dict:
        """Stop counting ``session``; its :meth:`counts`."""
        counts = self.counts(session)
        self._sessions = [x for x in self._sessions if x is not session]
        return counts

    def _total(self, counter: str) -> int:
        return sum(getattr(s, counter) for s in self._simulators.values())

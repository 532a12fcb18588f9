"""Simulations of model variants at measured conditions, through the run layer (:mod:`fjfsim.batch`) and its store.

A *variant* is the base model (``None``) or a candidate extension; a *condition* is a scene with its
full parameter set (the scene's config updated with the measurement's overrides). Every run goes
through one :class:`fjfsim.batch.SimulationBatch` (dedup by spec and seed in the
:class:`~fjfsim.calibration.store.ResultStore`, a crash retried once, failures as NaN, one process
pool): runs are reused across candidates, folds, observables of one run and later diagnoses of the
same conditions. The base model's runs are those of the plain base material (and of any candidate at
its neutral value: the diagnosis takes those from the base).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from fjfsim.batch import Observable, SimulationBatch, replicate_seeds
from fjfsim.calibration.store import ResultStore
from fjfsim.simulation import DEFAULT_RAYLEIGH_FRACTION

from .candidates import Candidate


class ConditionRunner:
    """Responses of the base model and of candidate variants at conditions (see the module docstring)."""

    def __init__(self, base_material: dict, store: ResultStore, *, n_jobs: int = 2, base_seed: int = 0,
                 rayleigh_fraction: float = DEFAULT_RAYLEIGH_FRACTION, solver: dict | None = None, device: str = "cpu",
                 output_dir: str | Path = "outputs/diagnosis/simulations", run_fn=None):
        self.base_material = copy.deepcopy(dict(base_material))
        self.store = store
        self.base_seed = int(base_seed)
        self.batch = SimulationBatch(store=store, run_fn=run_fn, output_dir=output_dir,
                                     rayleigh_fraction=float(rayleigh_fraction), solver=dict(solver or {}),
                                     device=device, n_jobs=max(int(n_jobs), 1))
        self._keys: set[str] = set()
        self._sessions: list[dict] = []

    def close(self) -> None:
        self.batch.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def responses(self, candidate: Candidate | None, values, scene: str, params: dict, observable: str,
                  replicates: int) -> dict:
        """{"responses": (n_values, replicates) array, NaN where a run failed twice, "keys", "failures"}.

        ``values`` are the candidate's fitted-parameter values (ignored for the base model: one point)."""
        obs = Observable(scene, observable, dict(params), name=observable)
        if candidate is None:
            matrix, materials, points = np.zeros((1, 0)), [self.base_material], [{}]
        else:
            matrix = np.asarray(values, float).reshape(-1, 1)
            materials = [candidate.material(self.base_material, v) for v in matrix[:, 0]]
            points = [{candidate.path: float(v)} for v in matrix[:, 0]]
        seeds = replicate_seeds(matrix, int(replicates), self.base_seed)
        out = self.batch.run(obs, materials, seeds, points)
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
        failed = {f.key for f in self.batch.failures}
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
        return getattr(self.batch, counter)

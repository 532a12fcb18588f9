"""Simulations of models at measured conditions, through the calibration simulator and its store.

A *model* is the base model (``None``) or a tuple of candidates (:mod:`.candidates`: base parameters
and extensions) with a row of values each; a *condition* is a scene with its full parameter set (the
scene's config updated with the measurement's overrides). Every run goes through
:class:`fjfsim.calibration.simulator.Simulator` (dedup by spec and seed in the
:class:`~fjfsim.calibration.store.ResultStore`, a crash retried once, failures as NaN), one simulator
per (extensions switched on, condition, observable) sharing one process pool and one store: runs are
reused across candidates, models, observables of one run and later diagnoses of the same conditions.
An extension at its neutral value is switched off (:func:`~.candidates.model_material`), so such a
point is the base model's simulation. The base model is run as a one-point design at its own value of
one material entry, so its runs are exactly those of the plain base material.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from fjfsim.calibration.simulator import Observable, Simulator, get_path, local_executor
from fjfsim.calibration.store import ResultStore

from .candidates import Candidate, model_material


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

    def _simulator(self, extensions: tuple[Candidate, ...], scene: str, params: dict, observable: str) -> Simulator:
        key = (tuple(c.name for c in extensions), condition_key(scene, params, observable))
        if key not in self._simulators:
            base = model_material(self.base_material, extensions, [c.extension.defaults[c.parameter] for c in extensions])
            obs = Observable(scene, observable, dict(params), name=observable)
            self._simulators[key] = Simulator(base, obs, executor=self.executor, n_jobs=max(self.n_jobs, 1),
                                              **self.options)
        return self._simulators[key]

    def responses(self, model: Candidate | tuple[Candidate, ...] | None, values, scene: str, params: dict,
                  observable: str, replicates: int) -> dict:
        """{"responses": (n_rows, replicates) array, NaN where a run failed twice, "seeds", "keys", "failures"}.

        ``model``: None (the base model: one row, ``values`` ignored), a candidate or a tuple of them;
        ``values``: one row per point, one column per candidate. Rows are simulated in groups of equal
        extensions switched on (an extension at its neutral value is off)."""
        model = () if model is None else (model,) if isinstance(model, Candidate) else tuple(model)
        matrix = np.zeros((1, 0)) if not model else np.asarray(values, float).reshape(-1, len(model))
        groups: dict[tuple, list[int]] = {}
        for i, row in enumerate(matrix):
            on = tuple(c for c, v in zip(model, row) if c.kind == "extension" and not c.is_null(v))
            groups.setdefault(on, []).append(i)
        n, reps = len(matrix), int(replicates)
        out = {"responses": np.full((n, reps), np.nan), "seeds": np.zeros((n, reps), int),
               "keys": np.empty((n, reps), dtype=object), "failures": []}
        for on, rows in groups.items():
            sim = self._simulator(on, scene, params, observable)
            columns = [j for j, c in enumerate(model) if c.kind == "parameter" or c in on]
            if columns:
                factors, sub = [model[j].path for j in columns], matrix[np.ix_(rows, columns)]
            else:
                factors, sub = [self._identity], np.full((len(rows), 1), get_path(self.base_material, self._identity))
            unique, back = np.unique(sub, axis=0, return_inverse=True)  # a repeated row is the same point,
            part = sim.evaluate(factors, unique, replicates=reps)         # not more replicates (the Simulator's rule)
            for key in ("responses", "seeds", "keys"):
                out[key][rows] = part[key][np.ravel(back)]
            out["failures"] += part["failures"]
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

"""Multi-fidelity diagnosis: rows measured at a size that is costly to simulate run every candidate on their
scene's *cheap twin*, corrected by a few runs at the data's size (:class:`SizeCorrection`, methods of
:class:`.problem.Problem`).

**Twins** (``diagnosis.fidelity``: per scene, the parameters its twin overrides, e.g. the groove's 100 fruit
on a 0.6 m chute). A row is *twinned* when it asks for at least ``MIN_RATIO`` times the twin's fruit (the
default 300-fruit groove, a 400-fruit heap; the shipped small demonstration is not). Its base model runs
both at the data's size and on the twin, with the same seeds; every profile, fit and test after that runs
on the twin only.

**Correction.** Per twinned condition i, the data are mapped onto the twin's scale,

    y'_i = c_i(0) + (y_i - L_i(0)) / b_i,        var'_i = (s_i^2 / n_i + var L_i(0)) / b_i^2,

with L_i(0) and c_i(0) the base model's means at the data's size and on the twin, var L_i(0) the variance
of the former and b_i the twin's sensitivity relative to the data's size (1 until measured), so that every
chi^2 of the diagnosis is unchanged code on the twin's responses. (At the base model the twin's own
noise is counted once more than it needs to be: conservative.)

**The check at the data's size** (:meth:`SizeCorrection.check_at_size`): the selected model's fit is run at
the data's size and on the twin; b_i is the slope through the base model of the changes L_i(u) - L_i(0)
against c_i(u) - c_i(0) over every point so far, where the twin's changes resolve it (their squared t values
sum past 2^2; else 1), clipped to [1/4, 4]; the model
is refitted on the corrected twin, and while the refit moves (by ``CHECK_MOVED`` of a range or more, up to
``CHECK_ROUNDS`` times) the same is done at the refit. The last refit is run at the data's size: its chi^2
there, against the data with no twin in between, is the check the report states. No range end is ever
simulated at the data's size. The selection checks after each cause it accepts (:func:`.selection.select`), so
that the next step and the decision whether the model fits already use the twins' measured b; the
diagnosis checks its final model once more (free where nothing changed: the runs are in the store).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from . import statistics as st

MIN_RATIO = 2.0
"""A row is simulated on its scene's twin when it asks for at least this many times the twin's fruit."""
SLOPE_SE = 2.0
"""The twin's change at the fit must exceed this many SE of the change for b to be measured (else 1)."""
CHECK_ROUNDS = 3
"""Most times the fit is run at the data's size to measure b and refitted (each: one set of runs at that size)."""
CHECK_MOVED = 0.02
"""A refit that moved less than this (coded units of each candidate's range) from the point run ends the rounds."""
SLOPE_RANGE = (0.25, 4.0)
"""b is clipped to this range (a twin that moves the other way or barely at all is a poor twin: reported)."""


def fidelity_settings(value) -> dict:
    """``diagnosis.fidelity`` checked: {scene: {parameter: value}} with ``n_particles`` in each, every
    parameter one of the scene's config (a ValueError naming the setting otherwise)."""
    from fjfsim.runs.measured import DataError, scene_config

    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(f"diagnosis.fidelity = {value!r} must map scene names to their cheap twin's parameters")
    out = {}
    for scene, overrides in value.items():
        if not isinstance(overrides, Mapping):
            raise ValueError(f"diagnosis.fidelity.{scene} = {overrides!r} must map parameters to values")
        try:
            known = scene_config(str(scene))
        except DataError as exc:
            raise ValueError(f"diagnosis.fidelity.{scene}: {exc}") from None
        unknown = sorted(set(overrides) - set(known))
        if unknown:
            raise ValueError(f"diagnosis.fidelity.{scene}: unknown parameter(s) {unknown} of scene {scene}")
        n = overrides.get("n_particles")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"diagnosis.fidelity.{scene}.n_particles = {n!r} must be a whole number >= 1 "
                             "(a twin is a smaller batch of the same scene)")
        out[str(scene)] = dict(overrides)
    return out


def twin_parameters(rows, params, fidelity: Mapping) -> tuple[list[dict], np.ndarray]:
    """Each row's simulated parameters (its twin's where it is twinned: see the module docstring) and the mask
    of twinned rows."""
    sim, twinned = [], np.zeros(len(rows), bool)
    for i, (r, p) in enumerate(zip(rows, params)):
        twin = fidelity.get(r.scene)
        size = p.get("n_particles")
        if twin and size is not None and float(size) >= MIN_RATIO * float(twin["n_particles"]):
            sim.append({**p, **twin})
            twinned[i] = True
        else:
            sim.append(dict(p))
    return sim, twinned


class SizeCorrection:
    """The data at the twins' scale and the check at the data's size (the module docstring)."""

    def _init_size_correction(self, fidelity: Mapping) -> None:
        self.sim_params, self.twinned = twin_parameters(self.rows, self.params, fidelity)
        """What the candidates' runs simulate (a twinned row: its twin) and which rows are twinned."""
        self.y_data = self.y.copy()
        self.data_variance = self.sd ** 2 / self.n
        self.data_dof = np.where(self.n > 1, self.n - 1.0, np.inf)
        self.measured_dof = self.data_dof.copy()
        self.slope = np.ones(self.N)
        self.size_means = np.full(self.N, np.nan)
        self._size_ss = np.zeros(self.N)
        self._size_df = np.zeros(self.N)
        self._size_pooled: set = set()
        self.size_runs: list = [None] * self.N
        self.size_simulations: set[str] = set()
        self._slope_points: dict = {}
        """Per point run at both sizes: the twin's change, the change at the data's size and the former's SE."""
        self.size_checks: list[dict] = []
        """Every check at the data's size made (:meth:`check_at_size`), in order."""

    @property
    def size_noise_variance(self) -> np.ndarray:
        """Seed variance of one run at the data's size per twinned condition, pooled over its replicate sets."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self._size_df > 0, self._size_ss / np.where(self._size_df > 0, self._size_df, 1.0), np.nan)

    def _at_size(self, model, values, only) -> tuple[np.ndarray, np.ndarray, list]:
        """Means and variances of means at the data's size of the twinned conditions in ``only`` (NaN
        elsewhere), each replicate set pooled once into the size noise; and the runs."""
        model = tuple(model or ()) or None
        points = None if model is None else np.atleast_2d(values)
        means, counts, runs = np.full(self.N, np.nan), np.zeros(self.N), [None] * self.N
        conditions = list(np.flatnonzero(only))

        def at_size(i):  # the row's own parameters (self.params), not its twin's
            return self.note(self.runner.responses(model, points, self.rows[i].scene, self.params[i],
                                                   self.rows[i].observable, int(self.replicates[i])))

        got = self._map(at_size, conditions)
        for i, run in zip(conditions, got):
            runs[i] = run
            self.size_simulations.update(str(k) for k in np.ravel(run["keys"]))
            row = run["responses"][0]
            good = row[np.isfinite(row)]
            counts[i] = good.size
            if good.size:
                means[i] = float(good.mean())
            ident = (i, tuple(str(k) for k in run["keys"][0]))
            if good.size >= 2 and ident not in self._size_pooled and self.stochastic[i]:
                self._size_pooled.add(ident)
                self._size_ss[i] += float(np.sum((good - good.mean()) ** 2))
                self._size_df[i] += good.size - 1
        noise = np.where(self.stochastic, self.size_noise_variance, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            variances = np.where(counts > 0, noise / np.maximum(counts, 1), np.nan)
        return means, variances, runs

    def run_base_at_size(self) -> None:
        """The base model at the data's size at every twinned condition (beside its twin's base runs)."""
        if not self.twinned.any():
            return
        means, _, runs = self._at_size(None, None, self.twinned)
        self.size_means = np.where(self.twinned, means, np.nan)
        self.size_runs = [runs[i] if self.twinned[i] else None for i in range(self.N)]
        self.apply_correction()

    def size_base_variance(self) -> np.ndarray:
        """Variance of the base model's mean at the data's size (twinned conditions; 0 elsewhere)."""
        reps = np.array([0 if r is None else int(np.isfinite(r["responses"][0]).sum()) for r in self.size_runs])
        noise = np.where(self.stochastic, self.size_noise_variance, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.twinned & (reps > 0), noise / np.maximum(reps, 1), 0.0)

    def apply_correction(self) -> None:
        """Map the twinned conditions' data onto their twins' scale (the module docstring); every surrogate is redone."""
        t = self.twinned
        if not t.any():
            return
        v_size = np.nan_to_num(self.size_base_variance())
        b = self.slope
        self.y = np.where(t, self.base_means + (self.y_data - self.size_means) / b, self.y_data)
        self.measured_variance = np.where(t, (self.data_variance + v_size) / b ** 2, self.data_variance)
        size_dof = np.where(self._size_df > 0, self._size_df, np.inf)
        self.measured_dof = np.where(t, st.welch_dof_variances(self.data_variance, self.data_dof, v_size, size_dof),
                                     self.data_dof)
        self._deterministic = None
        self._version += 1

    def at_size_means(self, means) -> np.ndarray:
        """Means on the twins' scale as predictions at the data's size: L(0) + b (c - c(0)) where twinned."""
        means = np.asarray(means, float)
        return np.where(self.twinned, self.size_means + self.slope * (means - self.base_means), means)

    def check_at_size(self, fit):
        """The fit checked at the data's size (the module docstring): (the refitted fit, the check as a dict);
        (``fit``, None) when no condition is twinned or the model is the base model."""
        if not self.twinned.any() or not fit.model:
            return fit, None
        t = self.twinned
        point, rounds = fit, []
        for _ in range(CHECK_ROUNDS):
            twin_m, twin_v = self.simulate(point.model, point.u[None, :], only=t)
            self._record(point.model, point.u, twin_m[0], twin_v[0])
            size_m, size_v, _ = self._at_size(point.model, point.values[None, :], t)
            run_values = point.values
            base_v = self.size_base_variance()
            change_twin = twin_m[0] - self.base_means
            se_twin = np.sqrt(twin_v[0] + self.base_variances)
            change_size = size_m - self.size_means
            ok = np.isfinite(change_twin) & np.isfinite(change_size)
            self._slope_points[(tuple(c.path for c in point.model), point.values.round(12).tobytes())] = (
                np.where(ok, change_twin, 0.0), np.where(ok, change_size, 0.0), np.where(ok, se_twin, np.inf))
            # b through the base model, over every point run at both sizes so far (this diagnosis's checks)
            sxy = sum(ct * cs for ct, cs, _ in self._slope_points.values())
            sxx = sum(ct ** 2 for ct, _, _ in self._slope_points.values())
            resolved = sum((ct / se) ** 2 for ct, _, se in self._slope_points.values())
            with np.errstate(invalid="ignore", divide="ignore"):
                measured = t & (resolved > SLOPE_SE ** 2)
                ratio = np.where(measured, sxy / np.where(measured, sxx, 1.0), 1.0)
            slope = np.where(measured, np.clip(ratio, *SLOPE_RANGE), 1.0)
            self.slope = slope
            self.apply_correction()
            refit = self.cross_validate(self.fit(point.model, start=point.u))
            moved = float(np.max(np.abs(refit.u - point.u)))
            rounds.append({"values": point.values.tolist(), "refit": refit.values.tolist(), "moved_coded": moved,
                           "slopes": {self.rows[i].name: float(slope[i]) for i in np.flatnonzero(t)}})
            if moved < CHECK_MOVED:
                break
            point = refit
        if np.allclose(refit.values, run_values, rtol=0, atol=1e-12):
            check_m, check_v = size_m, size_v
        else:
            check_m, check_v, _ = self._at_size(refit.model, refit.values[None, :], t)
        # the check: at the data's size, no twin in between (other conditions: the fit's own simulated means)
        means = np.where(t, check_m, refit.means)
        sim_var = np.where(t, check_v, refit.variances)
        residual = self.y_data - means
        sim_dof = np.where(t, np.where(self._size_df > 0, self._size_df, np.inf), self.sim_dof)
        dof = st.welch_dof_variances(self.data_variance, self.data_dof, sim_var, sim_dof)
        terms = st.chi2_terms(residual, self.data_variance + sim_var, dof)
        finite = np.isfinite(terms)
        gof = st.goodness_of_fit(float(np.sum(terms[finite])), int(finite.sum()), len(refit.model))
        predicted = self.at_size_means(refit.means)
        z = residual / np.sqrt(self.data_variance + sim_var)
        rows = [{"name": self.rows[i].name, "twin": {k: v for k, v in self.sim_params[i].items()
                                                      if self.params[i].get(k) != v},
                 "slope": float(slope[i]), "slope_measured": bool(measured[i]), "slope_raw": float(ratio[i]),
                 "twin_change": _num(change_twin[i]), "twin_change_se": _num(se_twin[i]),
                 "size_change": _num(change_size[i]),
                 "size_change_se": _num(math.sqrt(size_v[i] + base_v[i]) if np.isfinite(size_v[i]) else math.nan),
                 "predicted_at_size": _num(predicted[i]), "simulated_at_size": _num(check_m[i]),
                 "measured": float(self.y_data[i]), "z": _num(z[i])} for i in np.flatnonzero(t)]
        self.size_checks.append({"model": [c.name for c in refit.model], "values": refit.values.tolist(),
                                 "goodness_of_fit": gof, "rounds": len(rounds)})
        return refit, {"model": [c.name for c in refit.model], "values_first": fit.values.tolist(),
                       "values": refit.values.tolist(), "rounds": rounds, "conditions": rows, "goodness_of_fit": gof,
                       "simulations_at_size": len(self.size_simulations)}


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None

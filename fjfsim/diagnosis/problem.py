"""The diagnosis problem: the measured conditions, the base model's runs, every simulation made and one
noise model for every chi^2 (:class:`Problem`). Its adaptive designs are in :mod:`.design`, its fits in
:mod:`.fitting`, what a fit says (intervals, held-out error) in :mod:`.inference`, the choice of causes in
:mod:`.selection`.

**One noise model.** A stochastic condition's seed-to-seed variance is pooled over every replicate set
(common seeds at every point); each stored variance of a mean is that estimate over its replicates and is
rescaled whenever the estimate changes, and the estimate is frozen once the profiles are simulated: the
null model's chi^2, every fit's and every test's use one variance and one dof per condition (a chi^2 of the
base runs' 2 dof beside one of the profiles' 40 would differ several-fold for the same residuals).
"""

from __future__ import annotations

import json
import weakref
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import statistics as st
from .candidates import Candidate
from .design import ProfileDesign
from .fidelity import SizeCorrection
from .fitting import Fitting, model_key
from .inference import FitInference
from .surrogate import JointPoint, ModelSurrogate, Profile

_MEMO: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class Problem(ProfileDesign, Fitting, FitInference, SizeCorrection):
    """The measured conditions, the base model's runs and every simulation a diagnosis makes."""

    def __init__(self, rows, params, runner, settings, log=print):
        self.rows, self.params, self.runner, self.s, self.log = list(rows), list(params), runner, settings, log
        self.y = np.array([r.mean for r in self.rows], float)
        self.sd = np.array([r.sd for r in self.rows], float)
        self.n = np.array([r.n for r in self.rows], float)
        self.measured_variance = self.sd ** 2 / self.n
        self.N = len(self.rows)
        self.stochastic = np.zeros(self.N, bool)
        self.replicates = np.ones(self.N, int)
        self._ss = np.zeros(self.N)
        self._df = np.zeros(self.N)
        self._pooled: set = set()
        self.profiles: dict[Candidate, Profile] = {}
        self.joint: dict[tuple, list[JointPoint]] = {}
        self.base_means = np.full(self.N, np.nan)
        self.base_variances = np.zeros(self.N)
        self.base_runs: list[dict] = []
        self._surrogates: dict[tuple, tuple[int, ModelSurrogate]] = {}
        self._deterministic = None
        self.promising_drop: float | None = None
        """chi^2 drop a candidate's lower bound must reach to be refined before it is fitted (None: always)."""
        self.used_keys: set[str] = set()
        self.failures: set[str] = set()
        self._version = 0
        self.noise_frozen = False
        self.deadline: float | None = None
        """time.perf_counter() after which a fit simulates nothing more (the searches after the selection)."""
        self._init_size_correction(getattr(settings, "fidelity", None) or {})
        groups: dict = {}
        self.run_group = np.array([groups.setdefault((r.scene, json.dumps(p, sort_keys=True, default=str)), len(groups))
                                   for r, p in zip(self.rows, self.sim_params)], int)
        """Conditions with one group id are observables of the same simulations (a heap's angle and height)."""
        """Once True (:meth:`freeze_noise`), new replicate sets no longer change the noise estimate."""

    # -- statistics ------------------------------------------------------------------------------

    @property
    def sim_dof(self) -> np.ndarray:
        return np.where(self._df > 0, self._df, np.inf)

    @property
    def noise_variance(self) -> np.ndarray:
        """Seed-to-seed variance of one run per stochastic condition, pooled over every replicate set
        simulated so far (NaN before two runs of a set succeed); 0 for a deterministic condition."""
        with np.errstate(invalid="ignore", divide="ignore"):
            pooled = np.where(self._df > 0, self._ss / np.where(self._df > 0, self._df, 1.0), np.nan)
        return np.where(self.stochastic, pooled, 0.0)

    def freeze_noise(self) -> None:
        """Fix the noise estimate from here on, so that every chi^2 the selection compares (the null
        model's, each fit's, each likelihood-ratio test's) uses one variance and one dof per condition."""
        self.noise_frozen = True

    def _rescale(self, i: int, factor: float) -> None:
        """Condition i's noise estimate changed by ``factor``: every stored variance of a mean of it
        (pooled / replicates) follows, so that values stored at different times stay comparable."""
        self.base_variances[i] *= factor
        for prof in self.profiles.values():
            prof.scale_variances(i, factor)
        for points in self.joint.values():
            for point in points:
                point.variances[i] *= factor
        self._version += 1

    def variance(self, sim_variances) -> np.ndarray:
        return self.measured_variance + np.asarray(sim_variances, float)

    def dof(self, sim_variances) -> np.ndarray:
        return st.welch_dof_variances(self.measured_variance, self.measured_dof, sim_variances, self.sim_dof)

    def chi2_terms(self, means, sim_variances) -> np.ndarray:
        residual = self.y - np.asarray(means, float)
        if self.stochastic.any():
            return st.chi2_terms(residual, self.variance(sim_variances), self.dof(sim_variances))
        if self._deterministic is None:  # every simulated variance is 0: dof and Bartlett factors are constants
            dof = self.dof(np.zeros(self.N))
            finite = np.isfinite(dof)
            self._deterministic = (np.where(finite, dof, 1.0), finite, st.bartlett_factor(np.where(finite, dof, 1.0)))
        dof, finite, factor = self._deterministic
        t2 = residual ** 2 / self.measured_variance
        return np.where(finite, (dof + 1.0) * np.log1p(t2 / dof) / factor, t2)

    def chi2(self, means, sim_variances, index=None) -> np.ndarray:
        terms = self.chi2_terms(means, sim_variances)
        if index is not None:
            terms = terms[..., index]
        return np.nansum(terms, axis=-1)

    # -- simulations -----------------------------------------------------------------------------

    def run_base(self) -> list[dict]:
        """The base model at every condition: two seeds at each scene's first condition decide whether the
        scene is deterministic (one seed then suffices) or stochastic (``replicates`` seeds)."""
        deterministic: dict[str, bool] = {}
        for i, r in enumerate(self.rows):
            if r.scene in deterministic:
                continue
            run = self.note(self.runner.responses(None, None, r.scene, self.sim_params[i], r.observable, 2))["responses"][0]
            ok = run[np.isfinite(run)]
            deterministic[r.scene] = bool(ok.size == 2 and ok[0] == ok[1])
        for i, r in enumerate(self.rows):
            self.stochastic[i] = not deterministic[r.scene]
            self.replicates[i] = self.s.replicates if self.stochastic[i] else 1
        def base(i):
            return self.note(self.runner.responses(None, None, self.rows[i].scene, self.sim_params[i],
                                                   self.rows[i].observable, int(self.replicates[i])))

        runs = self._map(base, range(self.N))
        lost = [i for i in range(self.N) if self.twinned[i] and not np.isfinite(runs[i]["responses"][0]).any()]
        for i in lost:  # a twin that is no test of its own (a heap too small to stand): the row runs at its own size
            self.log(f"[diagnose] {self.rows[i].name}: every run of its cheap twin {self.sim_params[i]} failed; "
                     "simulated at its own size instead")
            self.twinned[i] = False
            self.sim_params[i] = dict(self.params[i])
        for i, run in zip(lost, self._map(base, lost)):
            runs[i] = run
        if lost:
            groups: dict = {}
            self.run_group = np.array([groups.setdefault((r.scene, json.dumps(p, sort_keys=True, default=str)),
                                                         len(groups)) for r, p in zip(self.rows, self.sim_params)], int)
        responses = np.full((1, self.N, int(self.replicates.max())), np.nan)
        for i, run in enumerate(runs):
            responses[0, i, : run["responses"].shape[1]] = run["responses"][0]
        means, variances = self._summarise(responses, np.arange(self.N), {i: _run_keys(run) for i, run in enumerate(runs)})
        self.base_means, self.base_variances = means[0], variances[0]
        self.base_runs = runs
        self.run_base_at_size()
        return runs

    def restrict(self, valid: Sequence[int]) -> None:
        """Keep only conditions ``valid`` (those whose base runs did not all fail)."""
        idx = np.asarray(valid, int)
        for name in ("y", "sd", "n", "measured_variance", "stochastic", "replicates", "_ss", "_df", "base_means",
                     "base_variances", "run_group", "twinned", "y_data", "data_variance", "data_dof", "measured_dof",
                     "slope", "size_means", "_size_ss", "_size_df"):
            setattr(self, name, getattr(self, name)[idx])
        for name in ("rows", "params", "sim_params", "base_runs", "size_runs"):
            setattr(self, name, [getattr(self, name)[i] for i in idx])
        self._size_pooled = {(int(np.flatnonzero(idx == i)[0]), k) for i, k in self._size_pooled if i in idx}
        self._deterministic = None
        self.N = len(idx)

    def simulate(self, model: tuple, u, only=None) -> tuple[np.ndarray, np.ndarray]:
        """Simulated means and their variances at coded points ``u`` (m, k) of ``model``: (m, N) each; NaN at
        conditions not simulated -- insensitive to every candidate of the model, or outside ``only`` (a
        mask) -- and where every run failed."""
        u = np.atleast_2d(np.asarray(u, float))
        values = np.column_stack([self.actual(c, u[:, j]) for j, c in enumerate(model)])
        sensitive = np.zeros(self.N, bool)
        for c in model:
            prof = self.profiles.get(c)
            sensitive |= True if prof is None or prof.sensitive is None else prof.sensitive
        if only is not None:
            sensitive &= np.asarray(only, bool)
        conditions = np.flatnonzero(sensitive)
        runs = self._map(lambda i: self._responses(model, values, i), conditions)
        responses = np.full((len(u), self.N, int(self.replicates.max())), np.nan)
        for i, run in zip(conditions, runs):
            responses[:, i, : run["responses"].shape[1]] = run["responses"]
        return self._summarise(responses, conditions, {i: _run_keys(run) for i, run in zip(conditions, runs)})

    def _responses(self, model: tuple, values: np.ndarray, i: int) -> dict:
        """The runner's responses of condition i, remembered per runner (a later diagnosis of the same
        conditions asks the same points again; the result store would answer too, more slowly)."""
        memo = _MEMO.setdefault(self.runner, {})
        key = (model_key(model), values.round(12).tobytes(), self.rows[i].scene, json.dumps(self.sim_params[i],
               sort_keys=True, default=str), self.rows[i].observable, int(self.replicates[i]))
        if key not in memo:
            memo[key] = self.runner.responses(model, values, self.rows[i].scene, self.sim_params[i],
                                              self.rows[i].observable, int(self.replicates[i]))
        return self.note(memo[key])

    def note(self, run: dict) -> dict:
        """Count ``run``'s simulations as used by this diagnosis."""
        self.used_keys.update(str(k) for k in np.ravel(run["keys"]))
        self.failures.update(f.key for f in run["failures"])
        return run

    @staticmethod
    def actual(cand: Candidate, u) -> np.ndarray:
        """Actual values at coded u, exactly the null value where u is the null value's code."""
        u = np.asarray(u, float)
        return np.where(np.abs(u - cand.null_coded) < 1e-12, cand.null, cand.actual(np.clip(u, 0.0, 1.0)))

    def _summarise(self, responses, conditions, keys):
        """Means over replicates; variance of a mean: 0 (deterministic) or the replicate variance pooled over
        every distinct set of runs of the condition (``keys[i][row]``: its simulation keys), / R."""
        m, n = responses.shape[:2]
        means, variances = np.full((m, n), np.nan), np.full((m, n), np.nan)
        for i in conditions:
            reps = responses[:, i, :]
            ok = np.isfinite(reps)
            count = ok.sum(axis=1)
            with np.errstate(invalid="ignore"):
                means[:, i] = np.where(count > 0, np.nansum(np.where(ok, reps, 0.0), axis=1) / np.maximum(count, 1), np.nan)
            if self.stochastic[i]:
                before = self.noise_variance[i]
                for k, (row, c) in enumerate(zip(reps, count)):
                    ident = (i, keys[i][k])
                    if c >= 2 and ident not in self._pooled and not self.noise_frozen:  # each set pooled once
                        self._pooled.add(ident)
                        good = row[np.isfinite(row)]
                        self._ss[i] += float(np.sum((good - good.mean()) ** 2))
                        self._df[i] += c - 1
                pooled = self.noise_variance[i]
                if before > 0 and pooled != before:
                    self._rescale(i, pooled / before)
                variances[:, i] = np.where(count > 0, pooled / np.maximum(count, 1), np.nan)
            else:
                variances[:, i] = np.where(count > 0, 0.0, np.nan)
        return means, variances

    def _map(self, fn, items):
        items = list(items)
        if self.runner.n_jobs <= 1 or len(items) <= 1:
            return [fn(i) for i in items]
        self.runner.executor  # noqa: B018 - made once here, before the threads share it
        with ThreadPoolExecutor(self.runner.n_jobs) as pool:
            return list(pool.map(fn, items))


def _run_keys(run: dict) -> list[tuple]:
    """Per row of a runner's responses, its simulation keys."""
    return [tuple(str(k) for k in row) for row in run["keys"]]

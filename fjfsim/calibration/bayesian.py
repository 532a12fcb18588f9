"""Bayesian calibration: a Gaussian-process surrogate with its noise modelled, common random numbers,
several fidelities, and a verification stated with its confidence.

The surrogate (:mod:`fjfsim.runs.gp`) models every run: the mean response over all factors,
the seed-to-seed noise of each fidelity, and a constant offset between fidelities. A *fidelity* is
one observable of the simulator -- the same scene with other parameters, e.g. a 300-fruit heap to
screen and shape the response and the full 2000-fruit heap near the optimum -- with a relative
``cost``; the last one listed is the one calibrated and verified at.

Seeds (common random numbers). At every point and fidelity the j-th run uses seed ``base_seed + j``,
so every point sees the same seed sequence, and a point's first m runs at the top fidelity are its
m-seed verification, whichever steps asked for them. It is judged once, when they are all done
(:func:`fjfsim.calibration.target.verify`): passed (the search ends) or failed (never verified again,
its runs stay in the surrogate).

Each step fits the surrogate to every run so far and scores, for each point with fewer than m runs
at the top fidelity and for the best new point, the probability that its verification passes,

    P = Phi((T + e - M) / s) - Phi((T - e - M) / s),
    M = (S + r mu) / m,  s^2 = (r^2 sigma^2 + r sigma_n^2) / m^2,  r = m - (runs there),

(mu, sigma: the surrogate's latent mean and SD there at the top fidelity; sigma_n: its noise SD; S the
sum of the runs made; e the effective tolerance, tolerance - t sigma_n / sqrt(m) at confidence c > 0),
less ``centre_weight`` |x|^2 / k for a new point. Points whose P reaches ``verify_ratio`` times its
noise-limited ceiling 2 Phi(m e / (sigma_n sqrt(r))) - 1 are eligible; the one with the largest P / r
(chance of a pass per simulation still needed) gets ``batch`` more seeds. Without an eligible point
the search explores: ``batch`` points (the later ones chosen on a copy of the surrogate that believes
the earlier ones' predictions) where the expected gain in closeness to the target is largest, each at
the fidelity whose one run cuts the top-fidelity variance there most per unit of cost. The first
top-fidelity run goes to the best point already run at the cheapest fidelity, so that the offset
between fidelities is also seen directly, in a pair of runs at one point.

*Pooled verification.* A point the search proposes at the top fidelity that has no runs there yet, and that the
surrogate cannot tell from a point whose verification is part done -- |mu_x - mu_q| + sd(mu_x - mu_q) <=
sigma_n sqrt(2 / m_q), the difference of their latent means (from the joint posterior, so that near points'
correlated uncertainties cancel) within the SE of the difference of two m_q-seed verification means -- is run as
q: it takes q's next seeds and
counts towards q's verification, instead of starting a verification of its own (without this a search wandering
between near-identical points leaves each verification part done). ``pool_verifications`` turns it off.

``verification_seeds`` may be "auto": a point's m is set by its first run at the top fidelity, the
fewest seeds with which a point on target passes with probability 0.8 at the surrogate's noise then
(:func:`fjfsim.calibration.target.seeds_needed`), between ``min_verification_seeds`` and
``max_verification_seeds``. A verification not yet judged whose m the noise fitted since no longer lets pass (its
effective tolerance e <= 0: it would fail whatever its runs read) is re-sized to the m of one begun now (a sample size
re-estimated from the noise, not from its runs; the step's ``resized`` records it), and an option whose P is 0 never
takes seeds (the full-scale search of docs/calibration.md spent 3 of its 23 heaps on a 5-seed verification begun at
a low early noise, whose P and ceiling had both become 0).

*Noise-limited.* When the fitted noise is such that even ``max_verification_seeds`` seeds (or the fixed
``verification_seeds``) at a point exactly on target would pass with probability below 0.8 (the power with
which ``auto`` sizes a verification), the tolerance cannot be shown reliably within the budget of seeds: the
search then works to the smallest tolerance that can be (:func:`fjfsim.calibration.target.achievable_tolerance`,
re-evaluated at every step) -- the point closest to
the target that the noise lets one verify -- and stops when a verification supports it (its
``tolerance_allowed`` within the working tolerance). The verification is still judged against the real
tolerance, so it says NOT met, and the result's ``noise_limited`` says why and what was shown instead.
(Without this every point's pass probability is 0 and the search would spend its whole budget on seeds
at whichever point had the fewest left.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats
from scipy.stats import qmc

from fjfsim.calibration import identifiability
from fjfsim.calibration.acquisition import expected_closeness_gain, log_p_within, maximise, p_within
from fjfsim.calibration.design import FactorSpace
from fjfsim.calibration.factors import factor_table, validate_factors
from fjfsim.calibration.runs import (
    Tally,
    TargetUnreachable,
    count_setting,
    finish,
    observable_dict,
    partial,
    run_design,
    verify_at,
)
from fjfsim.calibration.simulator import Simulator
from fjfsim.calibration.target import (
    VERIFICATION_POWER,
    Target,
    achievable_tolerance,
    effective_tolerance,
    seeds_needed,
)
from fjfsim.checks import check_range
from fjfsim.runs.batch import Observable
from fjfsim.runs.errors import CalibrationError
from fjfsim.runs.factors import FactorSpec
from fjfsim.runs.gp import GaussianProcess


@dataclass(frozen=True)
class Fidelity:
    """One fidelity: the simulator's observable of that name, and its cost relative to the top fidelity."""

    observable: str
    cost: float = 1.0


@dataclass(frozen=True)
class BayesSettings:
    """Settings of :func:`bayes`."""

    n_init: int = 3
    """Initial runs at the cheapest fidelity: the centre twice (two seeds: a first estimate of the
    noise), then a Latin hypercube of ``n_init - 2`` points over the coded box."""
    replicates: int = 1
    """Seeds per exploration run."""
    max_simulations: float = 60
    """Budget, in top-fidelity simulations (a cheaper run counts its ``cost``)."""
    verify_ratio: float = 0.5
    """Add verification seeds at a point once P(its verification passes) >= verify_ratio x the best
    P(pass) the noise allows for the seeds it still needs."""
    centre_weight: float = 0.02
    """Preference for settings near the centre of the ranges among equally good ones."""
    candidates: int = 2048
    noise_sd: float | None = None
    """Seed-to-seed SD of the response; None: fitted by the Gaussian process (one per fidelity)."""
    batch: int = 1
    """Simulations asked for per step (2 keeps both local cores busy, at times at a simulation more)."""
    min_verification_seeds: int = 5
    """Fewest seeds a verification takes when ``verification_seeds`` is "auto" (the paper's 5: an early,
    small estimate of the noise must not shrink a verification below it)."""
    max_verification_seeds: int = 20
    """Most seeds a verification may take when ``verification_seeds`` is "auto"."""
    seed: int = 0
    """Seed of the initial design and of the candidate points (not of the simulations)."""
    pool_verifications: bool = True
    """Run a new point the surrogate cannot tell from a part-done verification as that verification's point
    (module docstring: pooled verification)."""


@dataclass(frozen=True)
class _Seeds:
    """Seeds of a verification: ``fixed`` (``verification_seeds``), or, ``fixed`` None ("auto"), the fewest with
    which a point on target passes with probability 0.8, between ``fewest`` and ``most``."""

    fixed: int | None
    fewest: int
    most: int

    @property
    def largest(self) -> int:
        """The most seeds a verification may take."""
        return self.most if self.fixed is None else self.fixed

    def new(self, tolerance: float, confidence: float, noise_sd: float) -> int:
        """m of a verification begun now, at the tolerance worked to and the surrogate's noise SD."""
        if self.fixed is not None:
            return self.fixed
        return max(seeds_needed(tolerance, confidence, noise_sd, self.most) or self.most, self.fewest)


def _checked(simulator: Simulator, factors: Sequence[FactorSpec], target: Target,
             fidelities: Sequence[Fidelity] | None, verification_seeds: int | str,
             s: BayesSettings) -> tuple[list[Fidelity], list[Observable], FactorSpace, _Seeds]:
    """The fidelities (default: the simulator's observable), their observables, the factors' space and the
    verifications' seeds, once the inputs are checked: distinct fidelities measuring the target's observable,
    the top one the unit of cost, the counts in range, a budget that holds the initial design and one verification."""
    fidelities = list(fidelities or [Fidelity(simulator.observable().label)])
    names = [f.observable for f in fidelities]
    observables = [simulator.observable(n) for n in names]
    if len(set(names)) != len(names):
        raise CalibrationError(f"fidelities must be distinct observables, got {names}")
    if any(o.key != target.observable for o in observables):
        raise CalibrationError(f"the target is a {target.observable}; the fidelities measure "
                               f"{sorted({o.key for o in observables})}")
    for f in fidelities:
        check_range(f"cost of fidelity {f.observable}", f.cost, 0.0, low_open=True)
    if fidelities[-1].cost != 1.0:
        raise CalibrationError(f"the top fidelity ({names[-1]}) is the unit of cost: its cost must be 1, "
                               f"got {fidelities[-1].cost}")
    space = validate_factors(factors, simulator.base_material, minimum=1)
    min_verify = count_setting("min_verification_seeds", s.min_verification_seeds, 2)
    max_verify = count_setting("max_verification_seeds", s.max_verification_seeds, min_verify)
    n_fixed = None if verification_seeds == "auto" else count_setting("verification_seeds", verification_seeds, 2)
    count_setting("replicates", s.replicates, 1)
    count_setting("n_init", s.n_init, 3)
    count_setting("candidates", s.candidates, 16)
    count_setting("batch", s.batch, 1)
    check_range("max_simulations", s.max_simulations, 0.0, low_open=True)
    if s.max_simulations < fidelities[0].cost * s.n_init * s.replicates + (n_fixed or 2):
        raise CalibrationError(f"max_simulations {s.max_simulations} cannot hold the initial design "
                               f"({s.n_init} x {s.replicates} at cost {fidelities[0].cost:g}) and one verification")
    if not 0 < s.verify_ratio <= 1:
        raise CalibrationError(f"verify_ratio must be in (0, 1], got {s.verify_ratio}")
    if s.noise_sd is not None:
        check_range("noise_sd", s.noise_sd, 0.0, low_open=True)
    return fidelities, observables, space, _Seeds(n_fixed, min_verify, max_verify)


_Request = tuple[np.ndarray, int, int]  # what a step asks to run: (coded point, fidelity index, seeds)


class _SearchState:
    """The points run and their runs per fidelity, with each point's verification (module docstring: seeds).

    ``points``: the coded points run, one entry per distinct point (within 1e-9); ``runs[point][fidelity]``: its
    responses in seed order, the j-th at seed ``base_seed + j`` (NaN: failed); ``verify_count[point]``: the seeds m
    of its verification, fixed by its first top-fidelity run; ``judged[point]``: its verification, once judged."""

    def __init__(self, simulator: Simulator, tally: Tally, paths: list[str], space: FactorSpace,
                 fidelities: list[Fidelity], target: Target):
        self.simulator, self.tally, self.paths, self.space, self.target = simulator, tally, paths, space, target
        self.fidelities, self.names, self.top = fidelities, [f.observable for f in fidelities], len(fidelities) - 1
        self.cost = {f.observable: f.cost for f in fidelities}
        self.points: list[np.ndarray] = []
        self.runs: list[list[list[float]]] = []
        self.verify_count: dict[int, int] = {}
        self.judged: dict[int, dict] = {}

    def known(self, coded: np.ndarray) -> int | None:
        """The index of the point ``coded``; None if it has not been run."""
        return next((i for i, q in enumerate(self.points) if np.max(np.abs(q - coded)) < 1e-9), None)

    def index_of(self, coded: np.ndarray) -> int:
        """The index of the point ``coded``, added with no runs if it is new."""
        at = self.known(coded)
        if at is None:
            self.points.append(np.asarray(coded, dtype=float))
            self.runs.append([[] for _ in self.fidelities])
            at = len(self.points) - 1
        return at

    def seeds_of(self, at: int | None, new: int) -> int:
        """m of the verification at point ``at``: fixed by its first top-fidelity run, else ``new``."""
        return self.verify_count[at] if at in self.verify_count else new

    def spent(self) -> float:
        """The simulations made, in top-fidelity simulations (each counts its fidelity's cost)."""
        return sum(self.cost[f] * len(keys) for f, keys in self.tally.by_observable.items())

    def cost_of(self, requests: list[_Request]) -> float:
        """What ``requests`` cost, in top-fidelity simulations."""
        return sum(self.cost[self.names[f]] * n for _, f, n in requests)

    def training(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every completed run: coded points, responses, fidelity indices (the surrogate's training data)."""
        xs, ys, fs = [], [], []
        for p, by_fid in zip(self.points, self.runs):
            for fid, values in enumerate(by_fid):
                for y in values:
                    if np.isfinite(y):
                        xs.append(p), ys.append(y), fs.append(fid)
        return np.array(xs), np.array(ys), np.array(fs, dtype=int)

    def initial(self, design: np.ndarray, replicates: int) -> dict:
        """Run the coded ``design`` at the cheapest fidelity, ``replicates`` seeds a row: its :func:`run_design`."""
        run0 = run_design(self.simulator, self.tally, self.paths, self.space.to_actual(design), replicates,
                          self.names[0])
        for coded, ys in zip(design, run0["responses"]):
            self.runs[self.index_of(coded)][0].extend(float(v) for v in ys)  # a repeated row ran with the next seeds
        return run0

    def begin_verifications(self, requests: list[_Request], seeds: int) -> None:
        """A point's verification size is fixed by its first top-fidelity run: ``seeds`` where ``requests`` make it."""
        for coded, fid, _ in requests:
            if fid == self.top:
                self.verify_count.setdefault(self.index_of(coded), seeds)

    def simulate(self, requests: list[_Request]) -> list[tuple[int, int, np.ndarray]]:
        """Run ``requests``, all at once: (point index, fidelity, responses) of each (one evaluate per point keeps
        its seed offset right; the points' evaluates run side by side in threads over the shared batch, so that a
        batch of one-seed requests at different points fills every core)."""
        jobs, offset = [], {}
        for coded, fid, n in sorted(requests, key=lambda r: r[1]):  # cheapest fidelity first, as reported
            at = self.index_of(coded)
            start = offset.get((at, fid), len(self.runs[at][fid]))
            offset[(at, fid)] = start + n
            jobs.append((at, fid, n, start))

        def one(job):
            at, fid, n, start = job
            return run_design(self.simulator, self.tally, self.paths, self.space.to_actual(self.points[at][None, :]),
                              n, self.names[fid], seed_offset=start)["responses"][0]

        with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
            done = list(pool.map(one, jobs))
        out = []
        for (at, fid, _, _), responses in zip(jobs, done):
            self.runs[at][fid].extend(float(v) for v in responses)
            out.append((at, fid, responses))
        return out

    def judge(self, at: int, predicted: float) -> dict | None:
        """The verification at point ``at`` once its m top-fidelity runs are done (:func:`verify_at`), judged once."""
        m = self.verify_count.get(at)
        done = self.runs[at][self.top]
        if m is None or at in self.judged or len(done) < m or not np.all(np.isfinite(done[:m])):
            return None  # not yet, already, or never: a failed run there means its verification cannot pass
        self.judged[at] = verify_at(self.simulator, self.tally, self.paths, self.space.to_actual(self.points[at]), m,
                                    self.target, self.names[self.top],
                                    predicted=predicted)  # its m runs are done: read back, nothing simulated
        return self.judged[at]

    def resize(self, tolerance_of, new_seeds: int) -> dict[int, list[int]]:
        """Re-size every verification not yet judged whose m can no longer show the tolerance worked to at the
        surrogate's present noise (``tolerance_of(m)``, its e, <= 0: it cannot pass whatever its runs read) to
        ``new_seeds``, the m of one begun now, where that is larger: {point: [old m, new m]}. A sample size
        re-estimated from the noise alone, never from the point's own runs, so the verification's rule is kept
        (module docstring: seeds)."""
        resized = {}
        for q, m in self.verify_count.items():
            if q not in self.judged and new_seeds > m and tolerance_of(m) <= 0:
                self.verify_count[q] = new_seeds
                resized[q] = [m, new_seeds]
        return resized

    def part_done(self, other_than: int | None) -> list[tuple[int, np.ndarray, int, int]]:
        """The verifications begun, not all run, none failed, but that of point ``other_than``: (index, coded point,
        seeds m, seeds run)."""
        top = self.top
        return [(q, self.points[q], m, len(self.runs[q][top])) for q, m in self.verify_count.items()
                if q not in self.judged and q != other_than and 0 < len(self.runs[q][top]) < m
                and np.all(np.isfinite(self.runs[q][top]))]


@dataclass(frozen=True)
class _Plan:
    """What a step runs, and why: ``requests`` (the first the step's own), P(its verification passes) and the
    noise-limited ceiling of that P, and the part-done verifications requests were pooled into."""

    kind: str  # "verify" or "explore"
    requests: list[_Request]
    p_pass: float
    p_ceiling: float
    pooled: list[int]


class _Decision:
    """A step's decision, from the surrogate ``gp`` fitted to every run so far (module docstring): sigma_n its
    top-fidelity noise SD ``noise``, ``working`` the tolerance worked to, ``new_seeds`` the m of a verification
    begun now, ``candidates`` the coded points searched."""

    def __init__(self, gp: GaussianProcess, state: _SearchState, s: BayesSettings, target: Target, seeds: _Seeds,
                 working: float, noise: float, candidates: np.ndarray, rng: np.random.Generator):
        self.gp, self.state, self.s, self.rng, self.candidates = gp, state, s, rng, candidates
        self.goal, self.confidence, self.working, self.noise = target.value, target.confidence, working, noise
        self.top = state.top
        self.new_seeds = seeds.new(working, target.confidence, noise)

    def tolerance(self, m: int) -> float:
        """e of an m-seed verification: the working tolerance, less t sigma_n / sqrt(m) at confidence c > 0."""
        return effective_tolerance(self.working, self.confidence, self.noise, m) if self.confidence else self.working

    def ceiling(self, m: int, remaining: int) -> float:
        """The P(pass) the noise allows an m-seed verification with r = ``remaining`` seeds to run:
        2 Phi(m e / (sigma_n sqrt(r))) - 1."""
        e = self.tolerance(m)
        return 0.0 if e <= 0 else 2 * stats.norm.cdf(e * m / (self.noise * math.sqrt(remaining))) - 1

    def p_new(self, x: np.ndarray, m: int) -> float:
        """P(pass) of an m-seed verification at ``x``, none of its runs made (M = mu, s^2 = sigma^2 + sigma_n^2 / m)."""
        mu, sd = self.gp.predict(x)
        return float(p_within(mu, np.sqrt(sd**2 + self.noise**2 / m), self.goal, self.tolerance(m))[0])

    def penalty(self, x: np.ndarray) -> np.ndarray:
        """The preference for the centre: ``centre_weight`` |x|^2 / k, per row of ``x``."""
        return self.s.centre_weight * np.sum(np.atleast_2d(x) ** 2, axis=1) / self.candidates.shape[1]

    def pass_score(self, x: np.ndarray) -> np.ndarray:
        """log P(pass) of a verification begun at each row of ``x``, less :meth:`penalty`."""
        mu, sd = self.gp.predict(x)
        m = self.new_seeds
        return log_p_within(mu, np.sqrt(sd**2 + self.noise**2 / m), self.goal, self.tolerance(m)) - self.penalty(x)

    def twin_of(self, x: np.ndarray) -> int | None:
        """The part-done verification point ``x`` is run as (pooled verification); None: its own."""
        at = self.state.known(x)
        if not self.s.pool_verifications or (at is not None and self.state.runs[at][self.top]):
            return None  # x has top-fidelity runs of its own
        return verification_twin(self.gp, x, self.state.part_done(at), self.noise)

    def options(self) -> tuple[list[tuple[float, int, int | None, np.ndarray, int]], int | None]:
        """The verifications that may take seeds, (P(pass), runs still needed r, point index or None for a new point,
        coded point, m): every point with fewer than m top-fidelity runs, none failed, and the best new point, unless
        the surrogate cannot tell it from a part-done verification: then that one's index (its twin) instead."""
        state, top, m_new = self.state, self.top, self.new_seeds
        options = []
        for at, by_fid in enumerate(state.runs):
            m = state.seeds_of(at, m_new)
            values = np.array(by_fid[top][:m])
            if at in state.judged or len(values) >= m or not np.all(np.isfinite(values)):
                continue  # judged, or a failed run there: its verification cannot pass
            r = m - len(values)
            mu, sd = self.gp.predict(state.points[at])
            p = p_within((values.sum() + r * mu) / m, np.sqrt(r * r * sd**2 + r * self.noise**2) / m, self.goal,
                         self.tolerance(m))
            options.append((float(p[0]), r, at, state.points[at], m))
        fresh = maximise(self.pass_score, self.candidates[np.argsort(self.pass_score(self.candidates))[-8:]], self.rng)
        fresh_twin = self.twin_of(fresh) if state.known(fresh) is None else None
        if state.known(fresh) is None and fresh_twin is None:  # a twin's verification is already an option
            options.append((self.p_new(fresh, m_new), m_new, None, fresh, m_new))
        return options, fresh_twin

    def plan(self) -> _Plan:
        """``batch`` more seeds for the eligible option (P >= ``verify_ratio`` x its ceiling) with the largest P / r;
        without one, explore (:func:`_explore`), a new top-fidelity point run as its twin's where it has one."""
        options, fresh_twin = self.options()
        eligible = [o for o in options if o[0] > 0 and o[0] >= self.s.verify_ratio * self.ceiling(o[4], o[1])]
        if eligible:
            p_pass, remaining, at, proposal, m = max(eligible, key=lambda o: o[0] / o[1])
            return _Plan("verify", [(proposal, self.top, min(self.s.batch, remaining))], p_pass,
                         self.ceiling(m, remaining), [at] if at is not None and at == fresh_twin else [])
        state = self.state
        requests = _explore(self.gp, state.points, state.runs, state.fidelities, self.candidates, self.goal, self.s,
                            self.penalty, self.rng)
        twins = [None if f != self.top else self.twin_of(x) for x, f, _ in requests]
        requests = [(x if q is None else state.points[q], f, n) for (x, f, n), q in zip(requests, twins)]
        at = state.known(requests[0][0])
        m = state.seeds_of(at, self.new_seeds)
        remaining = m - (0 if at is None else min(len(state.runs[at][self.top]), m))
        return _Plan("explore", requests, self.p_new(requests[0][0], m), self.ceiling(m, max(remaining, 1)),
                     [q for q in twins if q is not None])


def _check_reachable(gp: GaussianProcess, candidates: np.ndarray, goal: float, working: float, result: dict,
                     tally: Tally) -> None:
    """Raise :class:`TargetUnreachable` where, even with the surrogate's uncertainty doubled,
    P(|response - target| <= working) < 1e-6 at every candidate."""
    mean_c, sd_c = gp.predict(candidates)
    if log_p_within(mean_c, 2 * sd_c, goal, working).max() < math.log(1e-6):
        interval = (float(mean_c.min()), float(mean_c.max()))
        raise TargetUnreachable(
            f"target {goal:g} looks unreachable over the factor ranges: after {tally.counts()['used']} "
            f"simulations the surrogate's mean spans [{interval[0]:.4g}, {interval[1]:.4g}], and even with its "
            f"uncertainty doubled P(|response - target| <= {working:g}) < 1e-6 everywhere", interval,
            partial(result, tally))


def _noise_limited(judged: dict, tolerance: float, working: float, noise: float, seeds: int) -> dict:
    """The record of a noise-limited stop (module docstring): the verification ``judged`` supports the working
    tolerance, the best at most ``seeds`` seeds show at the fitted noise SD ``noise``."""
    return {"noise_sd": noise, "seeds": seeds, "tolerance": tolerance, "working_tolerance": working,
            "tolerance_allowed": judged["tolerance_allowed"],
            "statement": f"the tolerance {tolerance:g} cannot be shown with at most {seeds} seeds at the "
                         f"fitted seed-to-seed SD {noise:.3g} (a point exactly on target would pass with "
                         f"probability < {VERIFICATION_POWER:g}); the search worked to +/- {working:.3g} instead and "
                         f"verified a point within {judged['tolerance_allowed']:.3g} of the target"}


def bayes(simulator: Simulator, factors: Sequence[FactorSpec], target: Target, *,
          fidelities: Sequence[Fidelity] | None = None, verification_seeds: int | str = 5,
          settings: BayesSettings = BayesSettings()) -> dict:
    """Bayesian calibration of the mean response to ``target`` (see the module docstring)."""
    s = settings
    fidelities, observables, space, seeds = _checked(simulator, factors, target, fidelities, verification_seeds, s)
    names, top = [f.observable for f in fidelities], len(fidelities) - 1
    paths, labels, k = [f.path for f in factors], [f.label for f in factors], len(factors)
    rng = np.random.default_rng(s.seed)
    init = np.vstack([np.zeros((2, k)), 2 * qmc.LatinHypercube(d=k, rng=rng).random(s.n_init - 2) - 1])
    simulator.check(paths, space.to_actual(np.vstack([init, -np.ones(k), np.ones(k)])))

    tally = Tally(simulator)
    result = {"strategy": "bayes", "observable": observable_dict(observables[-1]), "target": target.as_dict(),
              "factors": factor_table(factors, space), "settings": asdict(s),
              "fidelities": [{"observable": f.observable, "cost": f.cost, **observable_dict(o)}
                             for f, o in zip(fidelities, observables)],
              "phases": {}}
    goal, tolerance = target.value, target.tolerance
    state = _SearchState(simulator, tally, paths, space, fidelities, target)
    run0 = state.initial(init, s.replicates)
    result["phases"]["initial_design"] = {"design": "centre x 2 + Latin hypercube", "fidelity": names[0],
                                          "coded": init, **run0}
    iterations: list[dict] = []
    result["phases"]["iterations"] = iterations
    verification, verified_at, noise_limited, gp = None, None, None, None
    while True:
        obs_x, obs_y, obs_f = state.training()
        if len(obs_y) < 2:
            raise CalibrationError(f"only {len(obs_y)} simulations completed; cannot fit the surrogate",
                                   partial(result, tally))
        gp = GaussianProcess(noise_sd=s.noise_sd, seed=s.seed).fit(
            obs_x, obs_y, obs_f, levels=len(fidelities), theta0=None if gp is None else gp.theta_)
        noise = max(gp.noise_sd_at(top), 1e-9)
        # the tolerance the search works to (module docstring: noise-limited)
        working = max(tolerance, achievable_tolerance(target.confidence, noise, seeds.largest))
        candidates = np.vstack([2 * qmc.Sobol(d=k, rng=rng).random(s.candidates) - 1, np.array(state.points)])
        if len(obs_y) >= 2 * k + 2:
            _check_reachable(gp, candidates, goal, working, result, tally)
        decision = _Decision(gp, state, s, target, seeds, working, noise, candidates, rng)
        resized = state.resize(decision.tolerance, decision.new_seeds)
        plan = decision.plan()
        if state.spent() + state.cost_of(plan.requests) > s.max_simulations + 1e-9:
            break
        proposal = plan.requests[0][0]
        mu, sd = gp.predict(proposal)
        step = {"simulations_before": tally.counts()["used"], "cost_before": state.spent(),
                "working_tolerance": working, "coded": dict(zip(labels, proposal)), "gp_mean": float(mu[0]),
                "gp_sd": float(sd[0]), "noise_sd": noise, "p_pass": plan.p_pass, "p_pass_ceiling": plan.p_ceiling,
                "kind": plan.kind, "fidelity": names[plan.requests[0][1]], "pooled_into": plan.pooled,
                "resized": resized}
        state.begin_verifications(plan.requests, decision.new_seeds)
        done = state.simulate(plan.requests)
        at, _, values = done[0]
        step |= {"point": at, "runs_at_point": len(state.runs[at][top]), "responses": values,
                 "new_responses": [float(v) for _, _, vs in done for v in vs],
                 "also": [{"point": a, "fidelity": names[f], "responses": vs} for a, f, vs in done[1:]]}
        judged_now = state.judge(at, float(mu[0]))
        if judged_now is not None:
            step |= {"verification_mean": judged_now["mean"], "met": judged_now["met"]}
        iterations.append(step)
        if judged_now is not None and judged_now["met"]:
            verification, verified_at = judged_now, state.points[at]
            break
        if judged_now is not None and working > tolerance and judged_now["tolerance_allowed"] <= working:
            verification, verified_at = judged_now, state.points[at]  # the best the noise lets one show: stop here
            noise_limited = _noise_limited(judged_now, tolerance, working, noise, seeds.largest)
            break
    result["noise_limited"] = noise_limited
    return _report(result, state, gp, obs_y, verification, verified_at, labels, s)


def _report(result: dict, state: _SearchState, gp: GaussianProcess, obs_y: np.ndarray, verification: dict | None,
            verified_at: np.ndarray | None, labels: list[str], s: BayesSettings) -> dict:
    """``result`` completed once the search has stopped: how (:func:`_conclusion`), the surrogate fitted to the
    runs ``obs_y``, its noise and offsets beside the runs', the identifiability at the optimum, the optimum and
    the verification reported, the cost; then :func:`finish`."""
    target, names, paths, space = state.target, state.names, state.paths, state.space
    verification, optimum_coded = _conclusion(result, verification, verified_at, state.judged, state.points, labels,
                                              gp, target.value, s.max_simulations)
    optimum = space.to_actual(optimum_coded)
    result["model"] = _model_summary(gp, labels, names, state.runs, obs_y)
    result["noise"] = noise_check(state.runs, names, gp)
    result["offsets"] = offsets(gp, state.runs, names)
    result["identifiability"] = identifiability.analyse(identifiability.gp_predictor(gp, state.top), optimum_coded,
                                                        space, paths, target, seed=s.seed)
    result["optimum"] = {"coded": dict(zip(labels, optimum_coded)), "actual": dict(zip(paths, optimum)),
                         "by_label": dict(zip(labels, optimum)), "predicted": float(gp.predict(optimum_coded)[0][0])}
    result["verification"] = verification
    result["cost"] = state.spent()
    return finish(result, state.simulator, state.tally, paths, optimum)


def _conclusion(result: dict, verification: dict | None, verified_at, judged: dict, points, labels, gp, goal: float,
                max_simulations: float) -> tuple[dict | None, np.ndarray]:
    """How the search ended: ``result``'s ``stopped`` (noise-limited; the budget spent, with the factors at a range end
    named) and ``verifications``; the verification reported (the closest one made when none passed) and the coded
    optimum (its point, else the point whose surrogate mean is nearest the target)."""
    if result["noise_limited"] is not None:
        result["stopped"] = "noise-limited: " + result["noise_limited"]["statement"]
    if verification is None:
        result["stopped"] = f"simulation budget of {max_simulations:g} reached before a verification passed"
        if judged:  # report the closest verification that was made
            at = min(judged, key=lambda i: judged[i]["tolerance_allowed"])
            verification, verified_at = judged[at], points[at]
    result["verifications"] = [{"point": at, "coded": dict(zip(labels, points[at])), **v} for at, v in judged.items()]
    optimum_coded = (verified_at if verified_at is not None
                     else np.array(points)[np.argmin(np.abs(gp.predict(np.array(points))[0] - goal))])
    at_ends = [f"{label} at its {'low' if x < 0 else 'high'} end" for label, x in zip(labels, optimum_coded)
               if abs(x) >= 1 - 1e-9]
    if at_ends and result.get("stopped", "").startswith("simulation budget"):  # no verification passed
        mean = f" (verified mean {verification['mean']:.4g} against {goal:g})" if verification else ""
        result["stopped"] += (f"; the closest point found has {', '.join(at_ends)}{mean}: the target may lie "
                              "outside the factor ranges -- widen them (calibration.factors.<label>.low/high) "
                              "or check the target")
    return verification, optimum_coded


def verification_twin(gp: GaussianProcess, x: np.ndarray, part_done: Sequence[tuple[int, np.ndarray, int, int]],
                      noise_sd: float) -> int | None:
    """Of the part-done verifications ``part_done`` (index, coded point, seeds m, seeds run), the one with most runs
    whose point the surrogate cannot tell from ``x`` at the top fidelity:

        |mu_x - mu_q| + sd(mu_x - mu_q) <= noise_sd sqrt(2 / m),

    the predicted difference of their latent means (joint posterior: correlated uncertainty cancels) within the
    SE of the difference of two m-seed means; None if there is none."""
    twins = []
    for q, coded, m, done in part_done:
        mu, cov = gp.predict(np.vstack([x, coded]), full_cov=True)
        sd_difference = math.sqrt(max(cov[0, 0] + cov[1, 1] - 2 * cov[0, 1], 0.0))
        if abs(mu[0] - mu[1]) + sd_difference <= noise_sd * math.sqrt(2 / m):
            twins.append((done, q))
    return max(twins)[1] if twins else None


def _explore(gp, points, runs, fidelities, candidates, goal, s, penalty, rng) -> list[tuple[np.ndarray, int, int]]:
    """``s.batch`` exploration requests (coded point, fidelity, seeds): largest expected gain in closeness
    to the target at the top fidelity, later ones on a surrogate that believes the earlier predictions;
    each at the fidelity whose one run cuts the top-fidelity variance there most per unit of cost (the
    first top-fidelity run at the best point run at the cheapest one: a pair). ``runs`` None: no pairing."""
    top = len(fidelities) - 1
    requests, believer = [], gp
    best_distance = float(np.min(np.abs(gp.predict(np.array(points))[0] - goal)))
    for _ in range(s.batch):
        def improvement_score(x: np.ndarray, g=believer) -> np.ndarray:
            mu, sd = g.predict(x)
            return np.log(expected_closeness_gain(mu - goal, sd, best_distance) + 1e-300) - penalty(x)

        proposal = maximise(improvement_score, candidates[np.argsort(improvement_score(candidates))[-8:]], rng)
        fid = top
        if top > 0:
            before = believer.predict(proposal)[1][0] ** 2
            per_cost = [(before - believer.variance_after(proposal, top, proposal, f)[0]) / fidelities[f].cost
                        for f in range(len(fidelities))]
            fid = int(np.argmax(per_cost))
            cheap = [] if runs is None else [i for i, by_fid in enumerate(runs) if by_fid[0]]
            if fid == top and cheap and not any(by_fid[0] and by_fid[top] for by_fid in runs):
                # the first full run pairs with a cheap one: the best point already run at the cheapest fidelity
                ran = np.array([points[i] for i in cheap])
                proposal = ran[int(np.argmax(improvement_score(ran)))]
        requests.append((proposal, fid, s.replicates))
        believer = believer.conditioned(proposal[None, :], believer.predict(proposal, fid)[0], [fid])
    return requests


def _model_summary(gp: GaussianProcess, labels, names, runs, obs_y) -> dict:
    return {"kind": "gaussian process",
            "kernel": "constant + ARD linear + ARD Matern 5/2, a constant offset per higher fidelity, white noise "
                      "per fidelity",
            "length_scales_coded": dict(zip(labels, gp.length_scales)),
            "linear_weights": dict(zip(labels, gp.linear_weights)),
            "noise_sd": {name: gp.noise_sd_at(f) for f, name in enumerate(names)},
            "training_simulations": int(len(obs_y))}


def noise_check(runs, names, gp: GaussianProcess, confidence: float = 0.95) -> dict:
    """Per fidelity, the pooled seed-to-seed SD of the replicates (points with >= 2 runs), with its
    chi-square interval, beside the surrogate's fitted noise SD: ``consistent`` when the latter lies inside."""
    out = {}
    for f, name in enumerate(names):
        groups = [np.array([y for y in by_fid[f] if np.isfinite(y)]) for by_fid in runs]
        groups = [g for g in groups if len(g) >= 2]
        dof = int(sum(len(g) - 1 for g in groups))
        fitted = gp.noise_sd_at(f)
        entry = {"fitted_sd": fitted, "replicate_points": len(groups), "dof": dof}
        if dof:
            ss = float(sum(np.sum((g - g.mean()) ** 2) for g in groups))
            pooled = math.sqrt(ss / dof)
            lo = math.sqrt(ss / stats.chi2.ppf(0.5 + confidence / 2, dof))
            hi = math.sqrt(ss / stats.chi2.ppf(0.5 - confidence / 2, dof))
            entry |= {"pooled_sd": pooled, "interval": [lo, hi], "confidence": confidence,
                      "consistent": bool(lo <= fitted <= hi)}
        out[name] = entry
    return out


def offsets(gp: GaussianProcess, runs, names) -> dict:
    """Per higher fidelity: the surrogate's offset against the cheapest (mean, SD), and the direct
    estimate from paired points (run at both): mean of the differences of their means, with its SE."""
    out = {}
    for f, name in enumerate(names[1:], start=1):
        mean, sd = gp.offset(f)
        pairs = [(np.nanmean(by_fid[f]), np.nanmean(by_fid[0])) for by_fid in runs
                 if np.isfinite(by_fid[f]).any() and np.isfinite(by_fid[0]).any()] if runs else []
        diffs = np.array([a - b for a, b in pairs])
        entry = {"against": names[0], "fitted": mean, "fitted_sd": sd, "paired_points": len(diffs)}
        if len(diffs):
            entry["paired_mean"] = float(diffs.mean())
            entry["paired_se"] = float(diffs.std(ddof=1) / math.sqrt(len(diffs))) if len(diffs) > 1 else None
        out[name] = entry
    return out

"""Acquisition functions of the Bayesian calibration: how likely a setting hits the target, how much
closer it may bring us, and a vectorised search for the best setting in the coded box.

For a response Z ~ N(m, s^2) (a Gaussian-process prediction), target T and tolerance d:

* :func:`p_within` -- P(|Z - T| <= d) = Phi((T + d - m)/s) - Phi((T - d - m)/s), and
  :func:`log_p_within`, its logarithm, accurate far in the tails where P underflows;
* :func:`expected_closeness_gain` -- E[max(0, b - |Z - T|)]: the expected gain in closeness to the
  target over the best distance b so far (expected improvement of -|Z - T|).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats


def p_within(mean, sd, target: float, tolerance: float) -> np.ndarray:
    """P(|Z - target| <= tolerance) for Z ~ N(mean, sd^2)."""
    return np.exp(log_p_within(mean, sd, target, tolerance))


def log_p_within(mean, sd, target: float, tolerance: float) -> np.ndarray:
    """log P(|Z - target| <= tolerance), accurate far in the tails (where P underflows); -inf for a
    non-positive tolerance."""
    if tolerance <= 0:
        return np.full(np.shape(np.asarray(mean, dtype=float) + np.asarray(sd, dtype=float)), -np.inf)
    sd = np.maximum(np.asarray(sd, dtype=float), 1e-12)
    a = (target - tolerance - np.asarray(mean, dtype=float)) / sd
    b = (target + tolerance - np.asarray(mean, dtype=float)) / sd
    upper = a > 0  # both bounds above the mean: P = sf(a) - sf(b)
    lower = b < 0  # both below: P = cdf(b) - cdf(a)
    with np.errstate(divide="ignore"):
        log_p = np.log(np.maximum(stats.norm.cdf(b) - stats.norm.cdf(a), 1e-300))
        hi = stats.norm.logsf(a) + np.log1p(-np.exp(np.minimum(stats.norm.logsf(b) - stats.norm.logsf(a), -1e-300)))
        lo = stats.norm.logcdf(b) + np.log1p(-np.exp(np.minimum(stats.norm.logcdf(a) - stats.norm.logcdf(b), -1e-300)))
    return np.where(upper, hi, np.where(lower, lo, log_p))


def expected_closeness_gain(offset, sd, best: float) -> np.ndarray:
    """E[max(0, best - |Z|)] for Z ~ N(offset, sd^2) (offset = predicted mean - target).

    = best (Phi(b+) - Phi(b-)) - (E[Z; 0 < Z < best] - E[Z; -best < Z < 0]), with
    E[Z; u < Z < v] = m (Phi(bv) - Phi(bu)) + s (phi(bu) - phi(bv)) and b. = (. - m) / s."""
    m = np.asarray(offset, dtype=float)
    sd = np.maximum(np.asarray(sd, dtype=float), 1e-12)
    z = {v: (v - m) / sd for v in (-best, 0.0, best)}
    cdf = {v: stats.norm.cdf(b) for v, b in z.items()}
    pdf = {v: stats.norm.pdf(b) for v, b in z.items()}

    def partial_mean(u, v):
        return m * (cdf[v] - cdf[u]) + sd * (pdf[u] - pdf[v])

    value = best * (cdf[best] - cdf[-best]) - (partial_mean(0.0, best) - partial_mean(-best, 0.0))
    return np.maximum(value, 0.0)


def maximise(score: Callable, starts: np.ndarray, rng: np.random.Generator, radius: float = 1.0,
             per_start: int = 64) -> np.ndarray:
    """Best point of ``score`` (vectorised over rows) in the box |x_i| <= radius: a pattern search
    from each start with Gaussian steps of shrinking size, all points of a round scored at once."""
    starts = np.atleast_2d(starts)
    values = score(starts)
    for step in (0.3, 0.1, 0.03, 0.01):
        trial = np.clip(np.repeat(starts, per_start, axis=0) + step * rng.standard_normal(
            (len(starts) * per_start, starts.shape[1])), -radius, radius)
        trial_values = score(trial).reshape(len(starts), per_start)
        best = np.argmax(trial_values, axis=1)
        better = trial_values[np.arange(len(starts)), best] > values
        starts = np.where(better[:, None], trial.reshape(len(starts), per_start, -1)[np.arange(len(starts)), best],
                          starts)
        values = np.maximum(values, trial_values[np.arange(len(starts)), best])
    return starts[int(np.argmax(values))]

"""The statistics of the diagnosis, as plain functions of arrays (no simulation).

Residual of condition i: r_i = y_i - mu_i, measured mean y_i (sample SD s_i of one repeat, n_i
repeats) minus the model's mean mu_i (simulated, with variance v_sim,i: s_sim^2 / R over R seeds,
or a surrogate's predictive variance; 0 for a deterministic scene). Its variance is that of a
difference of two independent means, v_i = s_i^2 / n_i + v_sim,i, and t_i = r_i / sqrt(v_i).

The sample SD is an estimate, so t_i is Student-t, with the Welch-Satterthwaite degrees of freedom

    nu_i = v_i^2 / ((s_i^2/n_i)^2 / (n_i - 1) + v_sim,i^2 / dof_sim,i),

a term with n = 1 (an SD given as a known precision) or zero scatter counting as known (nu = inf).

**One chi^2 throughout.** Condition i contributes its Student-t deviance, the likelihood-ratio
statistic of a normal sample whose SD is estimated (-2 log of the t density relative to its peak),
divided by its Bartlett factor c(nu) = E[(nu + 1) log(1 + T^2 / nu)], T ~ t_nu, so that each term has
mean 1 under the right model:

    chi2_i = (nu_i + 1) log(1 + t_i^2 / nu_i) / c(nu_i)        (t_i^2 when nu_i = inf)

The sum chi2 = sum_i chi2_i is what every fit minimises, what the goodness of fit refers to
chi^2 with N - p degrees of freedom (p fitted parameters), what a likelihood-ratio test differences
(chi^2_k for k added parameters) and what a profile-likelihood interval cuts (chi2_min + the
chi^2_1 quantile). With sample SDs from 8 repeats the sum of 12 terms matches chi^2_12's quantiles
within 1 % up to the 99.9th percentile (checked by simulation); s^2/n taken as an exact variance
instead turns a -1.9 SD draw with a small sample SD into a "5.8 sigma" discrepancy.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import integrate, stats


def combined_variance(sd_meas, n_meas, var_sim) -> np.ndarray:
    """v = sd_meas^2 / n_meas + var_sim [observable units^2] (var_sim: variance of the model's mean)."""
    return np.asarray(sd_meas, float) ** 2 / np.asarray(n_meas, float) + np.asarray(var_sim, float)


def welch_dof(sd_meas, n_meas, var_sim, dof_sim) -> np.ndarray:
    """Welch-Satterthwaite degrees of freedom of the residual (inf where every term is known)."""
    n = np.asarray(n_meas, float)
    return welch_dof_variances(np.asarray(sd_meas, float) ** 2 / n, np.where(n > 1, n - 1.0, np.inf), var_sim, dof_sim)


def welch_dof_variances(var_a, dof_a, var_b, dof_b) -> np.ndarray:
    """Welch-Satterthwaite degrees of freedom of a sum of two variance estimates with their dof
    (nu = (a + b)^2 / (a^2 / nu_a + b^2 / nu_b); a term of infinite dof or zero variance counts as known)."""
    a, b = np.asarray(var_a, float), np.asarray(var_b, float)
    na, nb = np.asarray(dof_a, float), np.asarray(dof_b, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = np.where(np.isfinite(na) & (na > 0), a ** 2 / na, 0.0)
        tb = np.where((b > 0) & np.isfinite(nb) & (nb > 0), b ** 2 / nb, 0.0)
        nu = (a + b) ** 2 / (ta + tb)
    return np.where(ta + tb > 0, nu, np.inf)


@lru_cache(maxsize=None)
def _bartlett(nu: float) -> float:
    norm = math.exp(math.lgamma((nu + 1) / 2) - math.lgamma(nu / 2)) / math.sqrt(nu * math.pi)

    def density(t):  # (nu + 1) log(1 + t^2/nu) times Student's t density
        q = math.log1p(t * t / nu)
        return (nu + 1.0) * q * norm * math.exp(-0.5 * (nu + 1.0) * q)

    return 2.0 * integrate.quad(density, 0.0, np.inf, limit=200)[0]


_LOG_NU = np.linspace(0.0, math.log(1e6), 481)


@lru_cache(maxsize=1)
def _bartlett_table() -> np.ndarray:
    return np.array([_bartlett(float(math.exp(x))) for x in _LOG_NU])


def bartlett_factor(nu) -> np.ndarray:
    """c(nu) = E[(nu + 1) log(1 + T^2 / nu)] for T ~ t_nu (1 for nu = inf; 1.22 for nu = 7), interpolated
    in log nu from a table of quadratures (nu >= 1; within 1e-4 of the quadrature)."""
    nu = np.asarray(nu, float)
    finite = np.isfinite(nu) & (nu < 1e6)
    x = np.log(np.clip(np.where(finite, nu, 1.0), 1.0, 1e6))
    return np.where(finite, np.interp(x, _LOG_NU, _bartlett_table()), 1.0)


def chi2_terms(residual, variance, dof) -> np.ndarray:
    """Each condition's chi^2 contribution (see the module docstring); NaN residuals give NaN."""
    t2 = np.asarray(residual, float) ** 2 / np.asarray(variance, float)
    dof = np.broadcast_to(np.asarray(dof, float), t2.shape)
    finite = np.isfinite(dof) & (dof <= 1e6)
    safe = np.where(finite, dof, 1.0)
    deviance = np.where(finite, (safe + 1.0) * np.log1p(t2 / safe) / bartlett_factor(safe), t2)
    return deviance


def chi2(residual, variance, dof, axis=-1) -> np.ndarray:
    """sum of :func:`chi2_terms` over conditions (the last axis); NaN terms (failed runs) are skipped."""
    return np.nansum(chi2_terms(residual, variance, dof), axis=axis)


def residual_significance(residual, variance, dof) -> dict:
    """t = r / sqrt(v), its two-sided p from Student's t with ``dof`` (normal where inf), and its chi^2 term."""
    residual, variance, dof = (np.asarray(x, float) for x in (residual, variance, dof))
    t = residual / np.sqrt(variance)
    p = np.where(np.isinf(dof), 2 * stats.norm.sf(np.abs(t)),
                 2 * stats.t.sf(np.abs(t), np.where(np.isinf(dof), 1, dof)))
    return {"z": t, "p": p, "chi2": chi2_terms(residual, variance, dof)}


def goodness_of_fit(chi2_value: float, n_conditions: int, n_fitted: int = 0) -> dict:
    """chi^2 on N - p degrees of freedom, its p-value and chi^2 / dof."""
    dof = int(n_conditions) - int(n_fitted)
    p = float(stats.chi2.sf(chi2_value, dof)) if dof > 0 else math.nan
    return {"chi2": float(chi2_value), "dof": dof, "p": p,
            "reduced_chi2": float(chi2_value) / dof if dof > 0 else math.nan}


def acceptable_chi2(n_conditions: int, n_fitted: int, alpha: float) -> float:
    """The largest chi^2 a model with ``n_fitted`` parameters may have and still fit at level alpha."""
    dof = int(n_conditions) - int(n_fitted)
    return float(stats.chi2.isf(alpha, dof)) if dof > 0 else math.nan


def likelihood_ratio_test(chi2_null: float, chi2_model: float, extra_parameters: int) -> dict:
    """Delta chi^2 = chi2_null - chi2_model for a model with k more fitted parameters, on chi^2_k.

    (For an extension whose neutral value is a range end the null distribution is the mixture
    1/2 chi^2_0 + 1/2 chi^2_1; referring it to chi^2_1 is conservative.)"""
    k = int(extra_parameters)
    delta = max(float(chi2_null) - float(chi2_model), 0.0)
    return {"delta_chi2": delta, "k": k, "p": float(stats.chi2.sf(delta, k)) if k > 0 else math.nan}


def profile_interval(theta, profile, level: float = 0.95) -> dict:
    """Profile-likelihood confidence set {theta: profile(theta) <= min + chi^2_1(level)}.

    ``theta`` sorted, ``profile`` the chi^2 minimised over the other parameters. Returns the hull
    ``interval`` [lo, hi], its disjoint ``pieces`` (more than one: ``multimodal``), the ``local_minima``
    inside the set, and whether it reaches either end of the scanned range (``open_low``,
    ``open_high``: the data do not bound it there)."""
    theta, profile = np.asarray(theta, float), np.asarray(profile, float)
    cut = float(np.nanmin(profile)) + float(stats.chi2.isf(1.0 - level, 1))
    inside = profile <= cut
    pieces, start = [], None
    for k, flag in enumerate(inside):
        if flag and start is None:
            start = k
        if start is not None and (not flag or k == len(inside) - 1):
            end = k if flag else k - 1
            pieces.append([_crossing(theta, profile, start, -1, cut), _crossing(theta, profile, end, +1, cut)])
            start = None
    minima = [float(theta[k]) for k in range(len(theta)) if inside[k]
              and (k == 0 or profile[k] <= profile[k - 1]) and (k == len(theta) - 1 or profile[k] < profile[k + 1])]
    return {"interval": [pieces[0][0], pieces[-1][1]], "pieces": pieces, "multimodal": len(pieces) > 1,
            "local_minima": minima, "open_low": bool(inside[0]), "open_high": bool(inside[-1]), "cut": cut,
            "level": level}


def _crossing(theta, profile, k, direction, cut) -> float:
    """Where the profile crosses ``cut`` between point k (inside) and its neighbour in ``direction``."""
    j = k + direction
    if j < 0 or j >= len(theta):
        return float(theta[k])
    a, b = profile[k], profile[j]
    if not np.isfinite(b) or b == a:
        return float(theta[k])
    f = (cut - a) / (b - a)
    return float(theta[k] + min(max(f, 0.0), 1.0) * (theta[j] - theta[k]))


def trend(x, residual, standard_error) -> dict:
    """Weighted least-squares line of the residual against a condition variable x.

    Weights 1/se^2; the slope's SE from the weighted fit scaled by the residual scatter about the
    line (so a misstated SD does not fake a trend); t test with n - 2 degrees of freedom; with the
    Pearson correlation of the standardised residual r/se with x."""
    x, r, se = (np.asarray(v, float) for v in (x, residual, standard_error))
    n = x.size
    out = {"n": int(n), "slope": math.nan, "slope_se": math.nan, "p": math.nan, "correlation": math.nan}
    if n < 3 or np.ptp(x) == 0:
        return out
    w = 1.0 / se ** 2
    xm = np.sum(w * x) / np.sum(w)
    rm = np.sum(w * r) / np.sum(w)
    sxx = np.sum(w * (x - xm) ** 2)
    slope = np.sum(w * (x - xm) * (r - rm)) / sxx
    fitted = rm + slope * (x - xm)
    s2 = np.sum(w * (r - fitted) ** 2) / (n - 2)
    slope_se = math.sqrt(max(s2, 1e-300) / sxx)
    t = slope / slope_se
    z = r / se
    corr = float(np.corrcoef(x, z)[0, 1]) if np.ptp(z) > 0 else 0.0
    out.update(slope=float(slope), slope_se=float(slope_se), t=float(t), p=float(2 * stats.t.sf(abs(t), n - 2)),
               correlation=corr)
    return out


def bias(residual, standard_error, dof=None) -> dict:
    """Weighted mean residual of a group (weights 1/se^2) and its two-sided t test; the mean's degrees of
    freedom by Satterthwaite from the residuals' own ``dof`` (inf: a z test, as for known SDs)."""
    r, se = np.asarray(residual, float), np.asarray(standard_error, float)
    dof = np.full(r.shape, np.inf) if dof is None else np.asarray(dof, float)
    w = 1.0 / se ** 2
    mean = float(np.sum(w * r) / np.sum(w))
    mean_se = float(1.0 / math.sqrt(np.sum(w)))
    share = (w / np.sum(w)) ** 2 * se ** 2  # each residual's part of the mean's variance
    with np.errstate(divide="ignore"):
        nu = float(np.sum(share) ** 2 / np.sum(np.where(np.isfinite(dof), share ** 2 / dof, 0.0)))
    t = mean / mean_se
    p = 2 * stats.norm.sf(abs(t)) if not math.isfinite(nu) else 2 * stats.t.sf(abs(t), nu)
    return {"mean_residual": mean, "mean_residual_se": mean_se, "z": t, "dof": nu, "p": float(p)}


def folds(n: int, loo_up_to: int = 20, k: int = 10) -> list[np.ndarray]:
    """Held-out index sets: leave-one-condition-out for n <= ``loo_up_to``, else k interleaved folds."""
    if n <= loo_up_to:
        return [np.array([i]) for i in range(n)]
    return [np.arange(j, n, k) for j in range(k)]

"""The statistics of the diagnosis, as plain functions of arrays (no simulation).

Residual of condition i: r_i = y_i - mu_i, measured mean y_i (SD s_i of one repeat, n_i repeats)
minus simulated mean mu_i (SD s_sim,i over R_i replicates). Its variance is that of a difference
of two independent means,

    v_i = s_i^2 / n_i + s_sim,i^2 / R_i,

and z_i = r_i / sqrt(v_i). Both SDs are estimated from few repeats, so z_i follows Student's t
with the Welch-Satterthwaite degrees of freedom

    nu_i = v_i^2 / ((s_i^2/n_i)^2 / (n_i - 1) + (s_sim,i^2/R_i)^2 / (R_i - 1)),

a term with n = 1 (an SD given as a known precision) or with zero scatter (a deterministic
single-particle scene) counting as known (infinite degrees of freedom). Each z_i is mapped to the
normal deviate of equal tail probability (z_eq), so the global goodness of fit
chi^2 = sum z_eq,i^2 has N degrees of freedom (the base model was not fitted to these data).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def combined_variance(sd_meas, n_meas, sd_sim, n_sim) -> np.ndarray:
    """v = sd_meas^2 / n_meas + sd_sim^2 / n_sim [observable units^2]."""
    return np.asarray(sd_meas, float) ** 2 / np.asarray(n_meas, float) + \
        np.asarray(sd_sim, float) ** 2 / np.asarray(n_sim, float)


def welch_dof(sd_meas, n_meas, sd_sim, n_sim) -> np.ndarray:
    """Welch-Satterthwaite degrees of freedom of the residual (inf where every term is known)."""
    a = np.asarray(sd_meas, float) ** 2 / np.asarray(n_meas, float)
    b = np.asarray(sd_sim, float) ** 2 / np.asarray(n_sim, float)
    na, nb = np.asarray(n_meas, float), np.asarray(n_sim, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = np.where(na > 1, a ** 2 / (na - 1), 0.0)
        tb = np.where((nb > 1) & (b > 0), b ** 2 / (nb - 1), 0.0)
        nu = (a + b) ** 2 / (ta + tb)
    return np.where(ta + tb > 0, nu, np.inf)


def residual_significance(residual, variance, dof) -> dict:
    """z = r / sqrt(v), two-sided p from Student's t with ``dof`` (normal where inf), and z_eq."""
    residual, variance, dof = (np.asarray(x, float) for x in (residual, variance, dof))
    z = residual / np.sqrt(variance)
    p = np.where(np.isinf(dof), 2 * stats.norm.sf(np.abs(z)), 2 * stats.t.sf(np.abs(z), np.where(np.isinf(dof), 1, dof)))
    z_eq = np.sign(z) * stats.norm.isf(np.clip(p, 1e-300, 1.0) / 2)
    return {"z": z, "p": p, "z_equivalent": z_eq}


def goodness_of_fit(z_equivalent) -> dict:
    """chi^2 = sum z_eq^2 with N degrees of freedom, its p-value and chi^2 / dof."""
    z = np.asarray(z_equivalent, float)
    chi2 = float(np.sum(z ** 2))
    dof = int(z.size)
    return {"chi2": chi2, "dof": dof, "p": float(stats.chi2.sf(chi2, dof)) if dof else math.nan,
            "reduced_chi2": chi2 / dof if dof else math.nan}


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


def bias(residual, standard_error) -> dict:
    """Weighted mean residual of a group and its significance (z test with the stated SEs)."""
    r, se = np.asarray(residual, float), np.asarray(standard_error, float)
    w = 1.0 / se ** 2
    mean = float(np.sum(w * r) / np.sum(w))
    mean_se = float(1.0 / math.sqrt(np.sum(w)))
    return {"mean_residual": mean, "mean_residual_se": mean_se, "z": mean / mean_se,
            "p": float(2 * stats.norm.sf(abs(mean / mean_se)))}


def nested_f_test(chi2_base: float, chi2_model: float, extra_parameters: int, n: int) -> dict:
    """F = ((chi2_base - chi2_model) / k) / (chi2_model / (n - k)) for a model with k more fitted
    parameters than the base, on F(k, n - k); the known-variance likelihood-ratio p (chi^2_k of
    the difference) alongside. The F form divides by the extended model's own residual scatter, so a
    measurement SD stated too small does not turn noise into a cause."""
    k = int(extra_parameters)
    delta = max(float(chi2_base) - float(chi2_model), 0.0)
    out = {"delta_chi2": delta, "k": k, "dof_denominator": n - k, "F": math.nan, "p": math.nan,
           "p_likelihood_ratio": float(stats.chi2.sf(delta, k)) if k > 0 else math.nan}
    if n - k < 1 or k < 1:
        return out
    scale = max(float(chi2_model), 1e-12) / (n - k)
    f = (delta / k) / scale
    out.update(F=float(f), p=float(stats.f.sf(f, k, n - k)))
    return out


def folds(n: int, loo_up_to: int = 20, k: int = 10) -> list[np.ndarray]:
    """Held-out index sets: leave-one-condition-out for n <= ``loo_up_to``, else k interleaved folds."""
    if n <= loo_up_to:
        return [np.array([i]) for i in range(n)]
    return [np.arange(j, n, k) for j in range(k)]

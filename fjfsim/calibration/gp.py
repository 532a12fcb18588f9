"""A small Gaussian-process regressor with a fitted noise term (NumPy/SciPy only).

Kernel on coded inputs x (shape (k,)):

    k(x, x') = s_c^2 + sum_i w_i^2 x_i x'_i + s_f^2 Matern52(|x - x'|_l) + s_n^2 [same observation]

a constant, a linear trend with one weight per factor (so the surrogate extrapolates like a
first-order response surface where it has no data, and a factor without effect gets a small
weight), a Matern 5/2 term with one length scale per factor (ARD), and white noise
(the seed-to-seed scatter of a DEM run; replicates at one point inform it). Targets are
standardised; the log hyperparameters are fitted by maximising the log marginal likelihood plus
weak log-normal priors (BFGS, several starts), which keeps the fit sane with a handful of
points. Predictions are of the latent, noise-free response and its standard deviation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize

# Log-normal priors: (mean of log value, SD of log value), on standardised targets and coded inputs.
_PRIOR = {
    "constant": (np.log(0.5), 1.5),
    "linear": (np.log(0.5), 2.0),
    "signal": (np.log(0.5), 1.5),
    "length": (np.log(1.5), 0.75),
    "noise": (np.log(0.2), 1.5),
}
_BOUNDS = {"constant": (1e-3, 10.0), "linear": (1e-3, 30.0), "signal": (1e-3, 10.0), "length": (0.1, 30.0),
           "noise": (1e-3, 3.0)}


def _matern52(r: np.ndarray) -> np.ndarray:
    s = np.sqrt(5.0) * r
    return (1.0 + s + s * s / 3.0) * np.exp(-s)


@dataclass
class GaussianProcess:
    """Fit with :meth:`fit`; :meth:`predict` returns the latent mean and SD in the targets' units.

    ``noise_sd`` fixes the noise SD (targets' units) instead of fitting it."""

    noise_sd: float | None = None
    restarts: int = 2
    seed: int = 0

    def fit(self, x: np.ndarray, y: np.ndarray, theta0: np.ndarray | None = None) -> "GaussianProcess":
        """Fit to observations (rows of x, NaN targets dropped); ``theta0`` (log hyperparameters of
        an earlier fit with as many factors) is an extra start."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        y = np.asarray(y, dtype=float).ravel()
        keep = np.isfinite(y)
        x, y = x[keep], y[keep]
        if len(y) < 2:
            raise ValueError(f"a Gaussian process needs at least 2 finite observations, got {len(y)}")
        self.x_, self.k_ = x, x.shape[1]
        self.y_mean_, self.y_scale_ = float(y.mean()), float(y.std()) or 1.0
        z = (y - self.y_mean_) / self.y_scale_
        names = (["constant", "signal"] + ["length"] * self.k_ + ["linear"] * self.k_
                 + ([] if self.noise_sd is not None else ["noise"]))
        prior_mean = np.array([_PRIOR[n][0] for n in names])
        prior_sd = np.array([_PRIOR[n][1] for n in names])
        bounds = [tuple(np.log(_BOUNDS[n])) for n in names]
        lower, upper = np.array(bounds).T

        def objective(theta):
            # log posterior + a steep quadratic wall outside the bounds (BFGS is unconstrained; it runs
            # in NumPy, where L-BFGS-B's compiled core pays BLAS threading costs on such tiny problems)
            value, grad = self._neg_log_posterior(np.clip(theta, lower, upper), z)
            outside = np.minimum(theta - lower, 0.0) + np.maximum(theta - upper, 0.0)
            value += 0.5 * np.sum(((theta - prior_mean) / prior_sd) ** 2) + 50.0 * np.sum(outside**2)
            return value, grad + (theta - prior_mean) / prior_sd**2 + 100.0 * outside

        rng = np.random.default_rng(self.seed)
        extra = [] if theta0 is None or len(theta0) != len(names) else [np.asarray(theta0, dtype=float)]
        starts = [prior_mean] + extra + [np.clip(prior_mean + prior_sd * rng.standard_normal(len(names)),
                                         [b[0] for b in bounds], [b[1] for b in bounds]) for _ in range(self.restarts)]
        best = None
        for start in starts:
            result = optimize.minimize(objective, start, jac=True, method="BFGS", options={"gtol": 1e-4})
            if best is None or result.fun < best.fun:
                best = result
        self.theta_ = np.clip(best.x, lower, upper)
        self._factorise(self.theta_, z)
        return self

    @property
    def fitted_noise_sd(self) -> float:
        """Noise SD in the targets' units."""
        return float(self._noise_var(self.theta_) ** 0.5 * self.y_scale_)

    @property
    def length_scales(self) -> np.ndarray:
        """Matern length scales per factor (coded units)."""
        return np.exp(self.theta_[2 : 2 + self.k_])

    @property
    def linear_weights(self) -> np.ndarray:
        """Prior SD of the linear slope per factor, in the targets' units per coded unit."""
        return np.exp(self.theta_[2 + self.k_ : 2 + 2 * self.k_]) * self.y_scale_

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latent mean and SD at points x, each shape (m,)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        cross = self._kernel(self.theta_, x, self.x_)
        mean = cross @ self.alpha_
        v = cross @ self.chol_inv_.T  # = (L^-1 cross^T)^T
        prior_var = self._prior_diag(self.theta_, x)
        var = np.maximum(prior_var - np.sum(v * v, axis=1), 1e-12)
        return self.y_mean_ + self.y_scale_ * mean, self.y_scale_ * np.sqrt(var)

    # -- internals -----------------------------------------------------------------------------

    def _noise_var(self, theta) -> float:
        if self.noise_sd is not None:
            return (self.noise_sd / self.y_scale_) ** 2
        return float(np.exp(2 * theta[-1]))

    def _kernel(self, theta, a, b, parts: bool = False):
        c2, f2 = np.exp(2 * theta[:2])
        lengths = np.exp(theta[2 : 2 + self.k_])
        w2 = np.exp(2 * theta[2 + self.k_ : 2 + 2 * self.k_])
        diff = (a[:, None, :] - b[None, :, :]) / lengths
        r = np.sqrt(np.sum(diff * diff, axis=-1))
        matern = _matern52(r)
        k = c2 + (a * w2) @ b.T + f2 * matern
        if not parts:
            return k
        return k, c2, w2, f2, diff, r, matern

    def _prior_diag(self, theta, x) -> np.ndarray:
        c2, f2 = np.exp(2 * theta[:2])
        w2 = np.exp(2 * theta[2 + self.k_ : 2 + 2 * self.k_])
        return c2 + (x * x) @ w2 + f2

    def _factorise(self, theta, z) -> None:
        k = self._kernel(theta, self.x_, self.x_) + (self._noise_var(theta) + 1e-8) * np.eye(len(z))
        self.chol_ = linalg.cholesky(k, lower=True)
        self.alpha_ = linalg.cho_solve((self.chol_, True), z)
        self.chol_inv_ = linalg.solve_triangular(self.chol_, np.eye(len(z)), lower=True)

    def _neg_log_posterior(self, theta, z):
        """Negative log marginal likelihood and its gradient in the log hyperparameters."""
        x, n = self.x_, len(z)
        k, c2, w2, f2, diff, r, matern = self._kernel(theta, x, x, parts=True)
        noise = self._noise_var(theta)
        k = k + (noise + 1e-8) * np.eye(n)
        try:
            chol = linalg.cholesky(k, lower=True)
        except linalg.LinAlgError:
            return 1e10, np.zeros_like(theta)
        alpha = linalg.cho_solve((chol, True), z)
        nll = 0.5 * z @ alpha + np.sum(np.log(np.diag(chol))) + 0.5 * n * np.log(2 * np.pi)
        inner = np.outer(alpha, alpha) - linalg.cho_solve((chol, True), np.eye(n))
        s = np.sqrt(5.0) * r
        # d Matern52 / d log l_j = f2 * (5/3) (1 + s) exp(-s) * diff_j^2
        dmatern_common = f2 * (5.0 / 3.0) * (1.0 + s) * np.exp(-s)
        grads = [2 * c2 * np.ones((n, n)), 2 * f2 * matern]
        grads += [dmatern_common * diff[..., j] ** 2 for j in range(self.k_)]
        grads += [2 * w2[j] * np.outer(x[:, j], x[:, j]) for j in range(self.k_)]
        if self.noise_sd is None:
            grads.append(2 * noise * np.eye(n))
        grad = np.array([-0.5 * np.sum(inner * g) for g in grads])
        return float(nll), grad

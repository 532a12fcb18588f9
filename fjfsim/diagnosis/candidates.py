"""Candidate causes: one model extension with its fitted parameter on a grid, and fits by interpolation.

Each candidate is evaluated once on a grid of its fitted parameter, for all measured conditions;
every cross-validation fold then fits by interpolating the simulated response against the
parameter, condition by condition (monotone cubic PCHIP), so the folds share every simulation.
The grid holds the neutral value (where the extended model is the base model, so those runs are
the base model's) and points at 1, 1/2, 1/4, ... of the way from neutral to each end of the
parameter's range (``levels`` points per side): dense near neutral, where a small effect lives;
on a ``"log"`` parameter the same fractions are taken of log(value / neutral).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.optimize import minimize_scalar

from fjfsim.extensions import Extension, ExtensionParameter, material_with_extensions


@dataclass(frozen=True)
class Candidate:
    """An extension with one fitted parameter; its other parameters stay at their defaults."""

    extension: Extension
    parameter: ExtensionParameter

    @property
    def name(self) -> str:
        return self.extension.name

    @property
    def path(self) -> str:
        """Material path of the fitted parameter (``extensions.<name>.<parameter>``)."""
        return f"extensions.{self.name}.{self.parameter.name}"

    def values(self, value: float) -> dict:
        """Every parameter of the extension, the fitted one at ``value``."""
        return {**self.extension.defaults, self.parameter.name: float(value)}

    def material(self, base: dict, value: float) -> dict:
        return material_with_extensions(base, {self.name: self.values(value)})

    def grid(self, levels: int) -> np.ndarray:
        """Sorted grid of the fitted parameter, neutral included (see the module docstring)."""
        p = self.parameter
        points = {float(p.neutral)}
        for far in (p.low, p.high):
            if far == p.neutral:
                continue
            for k in range(int(levels)):
                u = 2.0 ** -k
                if p.scale == "log" and p.neutral > 0 and far > 0:
                    points.add(float(p.neutral * (far / p.neutral) ** u))
                else:
                    points.add(float(p.neutral + (far - p.neutral) * u))
        return np.array(sorted(points))


def candidates_for(names, base_material: dict) -> tuple[list[Candidate], list[dict]]:
    """Candidates by extension name (None: every registered one) and those skipped, with why.

    Skipped: an extension the base model already uses, or one filling a slot the base model's
    extensions fill (the diagnosis tests adding an effect), and one without exactly one fitted
    parameter (the grid fit is one-dimensional)."""
    from fjfsim.extensions import MATERIAL_KEY, available_extensions, load_extension

    names = sorted(available_extensions()) if names is None else list(names)
    in_base = {n: load_extension(n) for n in dict(base_material.get(MATERIAL_KEY) or {})}
    used_slots = {e.slot: n for n, e in in_base.items()}
    chosen, skipped = [], []
    for name in names:
        ext = load_extension(name)
        fitted = [p for p in ext.parameters if p.fitted]
        if name in in_base:
            skipped.append({"name": name, "reason": "already in the base model"})
        elif ext.slot in used_slots:
            skipped.append({"name": name, "reason": f"the base model's {used_slots[ext.slot]!r} fills its {ext.slot!r} slot"})
        elif len(fitted) != 1:
            skipped.append({"name": name, "reason": f"{len(fitted)} fitted parameters; the diagnosis fits exactly one"})
        else:
            chosen.append(Candidate(ext, fitted[0]))
    return chosen, skipped


@dataclass
class ResponseTable:
    """Simulated mean response of each condition at each grid value: ``means[k, i]`` at ``values[k]``."""

    values: np.ndarray
    means: np.ndarray
    _interpolants: list = field(default_factory=list, repr=False)

    def add(self, value: float, means_at_value: np.ndarray) -> None:
        values = np.append(self.values, float(value))
        means = np.vstack([self.means, np.asarray(means_at_value, float)[None, :]])
        order = np.argsort(values)
        self.values, self.means = values[order], means[order]
        self._interpolants = []

    def has(self, value: float, rtol: float = 1e-9) -> bool:
        scale = max(np.ptp(self.values), abs(value), 1e-300)
        return bool(np.any(np.abs(self.values - value) <= rtol * scale))

    def predict(self, theta) -> np.ndarray:
        """Interpolated responses at theta: shape (len(theta), n_conditions) (or (n_conditions,) for a scalar)."""
        if not self._interpolants:
            self._interpolants = [self._interpolant(i) for i in range(self.means.shape[1])]
        theta = np.asarray(theta, float)
        out = np.column_stack([f(np.atleast_1d(theta)) for f in self._interpolants])
        return out[0] if theta.ndim == 0 else out

    def _interpolant(self, i: int):
        ok = np.isfinite(self.means[:, i])
        x, y = self.values[ok], self.means[ok, i]
        if x.size == 0:
            return lambda t: np.full(np.shape(t), np.nan)
        if x.size == 1:
            return lambda t, c=float(y[0]): np.full(np.shape(t), c)
        f = PchipInterpolator(x, y, extrapolate=False)
        lo, hi = float(x[0]), float(x[-1])
        return lambda t: f(np.clip(t, lo, hi))


def fit(table: ResponseTable, measured: np.ndarray, variance: np.ndarray, index: np.ndarray,
        samples_per_interval: int = 32) -> tuple[float, float]:
    """The parameter minimising S = sum_i (y_i - f_i(theta))^2 / v_i over conditions ``index``
    (a dense scan of the grid's span, then a bounded Brent refinement): (theta, S)."""
    grid = table.values
    dense = np.unique(np.concatenate([np.linspace(a, b, samples_per_interval, endpoint=False)
                                      for a, b in zip(grid[:-1], grid[1:])] + [grid[-1:]]))
    y, v = measured[index], variance[index]

    def objective(theta):
        f = table.predict(np.atleast_1d(theta))[:, index]
        return np.nansum((y - f) ** 2 / v, axis=1)

    s = objective(dense)
    j = int(np.argmin(s))
    lo, hi = dense[max(j - 1, 0)], dense[min(j + 1, dense.size - 1)]
    best_theta, best_s = float(dense[j]), float(s[j])
    if hi > lo:
        res = minimize_scalar(lambda t: float(objective(t)[0]), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-6 * max(np.ptp(grid), 1e-300)})
        if res.success and res.fun < best_s:
            best_theta, best_s = float(res.x), float(res.fun)
    return best_theta, best_s


def departure(candidate: Candidate, theta: float) -> float:
    """How far theta is from neutral, as a fraction of the way to the range end on its side."""
    p = candidate.parameter
    far = p.high if theta >= p.neutral else p.low
    if far == p.neutral:
        return 0.0
    return abs(theta - p.neutral) / abs(far - p.neutral)


def is_neutral(candidate: Candidate, theta: float) -> bool:
    return math.isclose(theta, candidate.parameter.neutral, rel_tol=0.0,
                        abs_tol=1e-9 * abs(candidate.parameter.high - candidate.parameter.low))

"""Experimental designs in coded units and the mapping between coded and actual factor values.

Designs are plain functions returning coded matrices, shape (run_count, column_count); scaling to
actual units is a separate step (:class:`FactorSpace`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyDOE3
from scipy.interpolate import interp1d

from fjfsim.checks import check_count

# First row of the 12-run Plackett-Burman design (Plackett & Burman 1946, N = 12); the other
# factorial rows are its cyclic right shifts, and the last row is all -1.
PB12_GENERATOR = (1, -1, 1, 1, 1, -1, -1, -1, 1, -1, 1)


@dataclass(frozen=True)
class Factor:
    """One design factor: actual value `low` at coded -1, `center` at 0, `high` at +1.

    `levels` optionally adds explicit coded -> actual pairs (e.g. the paper's Table 6 maps coded
    +/-1.68 to rounded values). Between tabulated levels the map is piecewise linear; outside
    them it extends the nearest segment. Without `levels` and with the default centre it is the
    linear map x = (a - (low + high)/2) / ((high - low)/2).
    """

    name: str
    low: float
    high: float
    center: float | None = None
    levels: Mapping[float, float] | None = None
    _coded_knots: np.ndarray = field(init=False, repr=False, compare=False)
    _actual_knots: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("factor name must be non-empty")
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise ValueError(f"factor {self.name!r}: low and high must be finite, got {self.low}, {self.high}")
        if not self.low < self.high:
            raise ValueError(f"factor {self.name!r}: low must be < high, got low={self.low}, high={self.high}")
        center = 0.5 * (self.low + self.high) if self.center is None else self.center
        if not (math.isfinite(center) and self.low < center < self.high):
            raise ValueError(f"factor {self.name!r}: center {center} must lie strictly between low and high")
        object.__setattr__(self, "center", center)
        knots = {-1.0: self.low, 0.0: center, 1.0: self.high}
        for coded, actual in (self.levels or {}).items():
            coded, actual = float(coded), float(actual)
            if not (math.isfinite(coded) and math.isfinite(actual)):
                raise ValueError(f"factor {self.name!r}: level {coded} -> {actual} is not finite")
            if coded in knots and not math.isclose(knots[coded], actual, rel_tol=1e-9, abs_tol=1e-12):
                raise ValueError(
                    f"factor {self.name!r}: level table gives {actual} at coded {coded}, "
                    f"but low/center/high give {knots[coded]}"
                )
            knots[coded] = actual
        coded_knots = np.array(sorted(knots))
        actual_knots = np.array([knots[c] for c in coded_knots])
        if np.any(np.diff(actual_knots) <= 0):
            raise ValueError(f"factor {self.name!r}: actual levels must increase with the coded level")
        object.__setattr__(self, "_coded_knots", coded_knots)
        object.__setattr__(self, "_actual_knots", actual_knots)

    @property
    def is_linear(self) -> bool:
        """Whether coded -> actual is one affine map (all tabulated levels on the +/-1 line)."""
        return bool(np.allclose(self._actual_knots, self.linear_center + self.half_range * self._coded_knots))

    @property
    def linear_center(self) -> float:
        """Midpoint (low + high)/2 of the affine map through the +/-1 levels."""
        return 0.5 * (self.low + self.high)

    @property
    def half_range(self) -> float:
        """Half range (high - low)/2: actual units per coded unit on the +/-1 segment."""
        return 0.5 * (self.high - self.low)

    def to_actual(self, coded: np.ndarray | float) -> np.ndarray:
        """Actual values at coded levels."""
        return _extrapolating_map(self._coded_knots, self._actual_knots)(np.asarray(coded, dtype=float))

    def to_coded(self, actual: np.ndarray | float) -> np.ndarray:
        """Coded levels of actual values."""
        return _extrapolating_map(self._actual_knots, self._coded_knots)(np.asarray(actual, dtype=float))


def _extrapolating_map(x: np.ndarray, y: np.ndarray) -> interp1d:
    return interp1d(x, y, kind="linear", fill_value="extrapolate", assume_sorted=True)


@dataclass(frozen=True)
class FactorSpace:
    """Ordered factors; converts design matrices (rows = runs, columns = factors)."""

    factors: tuple[Factor, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "factors", tuple(self.factors))
        if not self.factors:
            raise ValueError("a factor space needs at least one factor")
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"factor names must be unique, got {self.names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.factors)

    def to_actual(self, coded: np.ndarray) -> np.ndarray:
        """Actual values of a coded matrix, shape (run_count, factor_count) or (factor_count,)."""
        coded = self._checked(coded)
        return np.stack([f.to_actual(coded[..., j]) for j, f in enumerate(self.factors)], axis=-1)

    def to_coded(self, actual: np.ndarray) -> np.ndarray:
        """Coded levels of an actual matrix, shape (run_count, factor_count) or (factor_count,)."""
        actual = self._checked(actual)
        return np.stack([f.to_coded(actual[..., j]) for j, f in enumerate(self.factors)], axis=-1)

    def _checked(self, values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        if values.shape[-1:] != (len(self.factors),):
            raise ValueError(
                f"expected {len(self.factors)} columns ({', '.join(self.names)}), got shape {values.shape}"
            )
        if not np.all(np.isfinite(values)):
            raise ValueError("factor values must be finite")
        return values


def plackett_burman(n_factors: int, n_dummy: int = 0, n_center: int = 0) -> np.ndarray:
    """Two-level Plackett-Burman screening design with dummy columns and centre points.

    Columns are the `n_factors` factors followed by the `n_dummy` dummy columns; the run count is
    the smallest multiple of 4 above the column count, followed by `n_center` rows of zeros. The
    12-run design is the cyclic one from :data:`PB12_GENERATOR` (runs 1-11 shift the generator
    right, run 12 is all -1); the paper's Table 3 holds the same 12 rows in another order. Other
    sizes come from ``pyDOE3.pbdesign``.
    """
    check_count("n_factors", n_factors, minimum=1)
    check_count("n_dummy", n_dummy, minimum=0)
    check_count("n_center", n_center, minimum=0)
    n_columns = n_factors + n_dummy
    if 4 * (n_columns // 4 + 1) == 12:
        generator = np.array(PB12_GENERATOR, dtype=float)
        factorial = np.vstack([np.roll(generator, shift) for shift in range(11)] + [-np.ones(11)])
        factorial = factorial[:, :n_columns]
    else:
        factorial = pyDOE3.pbdesign(n_columns)
    return np.vstack([factorial, np.zeros((n_center, n_columns))])


def central_composite(n_factors: int, alpha: str | float = "rotatable", n_center: int = 6) -> np.ndarray:
    """Circumscribed central composite design: 2^k factorial, 2k axial runs, centre runs.

    Factorial runs are in standard (Yates) order, first factor changing fastest; axial runs go
    -alpha, +alpha for each factor in turn (the order of the paper's Table 7). `alpha` is
    "rotatable" ((2^k)^(1/4), 1.682 for k = 3), "face" (1) or a positive number.
    """
    check_count("n_factors", n_factors, minimum=2)
    check_count("n_center", n_center, minimum=0)
    if alpha == "rotatable":
        alpha = (2.0**n_factors) ** 0.25
    elif alpha == "face":
        alpha = 1.0
    elif isinstance(alpha, str) or not (math.isfinite(alpha) and alpha > 0):
        raise ValueError(f"alpha must be 'rotatable', 'face' or a positive number, got {alpha!r}")
    factorial = pyDOE3.ff2n(n_factors)[:, ::-1]
    axial = np.vstack([sign * alpha * np.eye(n_factors)[i] for i in range(n_factors) for sign in (-1.0, 1.0)])
    return np.vstack([factorial, axial, np.zeros((n_center, n_factors))])


def box_behnken(n_factors: int, n_center: int) -> np.ndarray:
    """Box-Behnken design (edge midpoints of the +/-1 cube) with `n_center` centre runs."""
    check_count("n_factors", n_factors, minimum=3)
    check_count("n_center", n_center, minimum=0)
    edges = pyDOE3.bbdesign(n_factors, center=0)
    return np.vstack([edges, np.zeros((n_center, n_factors))])


def steepest_ascent_path(center: Sequence[float], step: Sequence[float], n_steps: int) -> np.ndarray:
    """Path center + i * step for i = 0..n_steps in actual units, shape (n_steps + 1, factor_count)."""
    center = np.asarray(center, dtype=float)
    step = np.asarray(step, dtype=float)
    check_count("n_steps", n_steps, minimum=1)
    if center.ndim != 1 or center.shape != step.shape:
        raise ValueError(f"center and step must be vectors of equal length, got shapes {center.shape}, {step.shape}")
    if not (np.all(np.isfinite(center)) and np.all(np.isfinite(step))):
        raise ValueError("center and step must be finite")
    if not np.any(step):
        raise ValueError("step must be non-zero in at least one factor")
    return center + np.arange(n_steps + 1)[:, None] * step


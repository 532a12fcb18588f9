"""Statistics of designed experiments: screening ANOVA, second-order response surfaces, targets.

All designs are in coded units. An ANOVA is a list of rows, each a dict with keys ``source``,
``sum_of_squares``, ``df``, ``mean_square``, ``f_value``, ``p_value`` (None where not applicable,
including F and p when the residual mean square is zero). Fits use statsmodels OLS.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import statsmodels.api as sm
from scipy import optimize, stats

from fjfsim.calibration.design import FactorSpace

Term = tuple[int, ...]
"""Model term as factor indices: (i,) linear, (i, j) with i < j interaction, (i, i) square."""


def quadratic_terms(n_factors: int) -> tuple[Term, ...]:
    """Full second-order terms, Design-Expert order: A, B, .., AB, AC, .., A2, B2, .."""
    linear = [(i,) for i in range(n_factors)]
    interactions = [(i, j) for i in range(n_factors) for j in range(i + 1, n_factors)]
    squares = [(i, i) for i in range(n_factors)]
    return tuple(linear + interactions + squares)


def term_name(term: Term, labels: Sequence[str]) -> str:
    """Name of a term: "A", "AD", "A2" for one-letter labels, else "a*d", "a^2"."""
    if not term:
        return "Intercept"
    names = [labels[i] for i in term]
    single_letters = all(len(n) == 1 for n in names)
    if len(term) == 2 and term[0] == term[1]:
        return names[0] + ("2" if single_letters else "^2")
    return ("" if single_letters else "*").join(names)


def model_matrix(coded: np.ndarray, terms: Sequence[Term]) -> np.ndarray:
    """Columns [1, term_1, term_2, ..] evaluated at coded points, shape (run_count, 1 + len(terms))."""
    coded = np.atleast_2d(np.asarray(coded, dtype=float))
    columns = [np.ones(len(coded))] + [np.prod(coded[:, list(term)], axis=1) for term in terms]
    return np.column_stack(columns)


def main_effects(design: np.ndarray, response: np.ndarray, labels: Sequence[str]) -> dict[str, float]:
    """Effect of each two-level column: mean response at +1 minus mean at -1 (centre runs ignored)."""
    design, response = _checked_data(design, response, labels)
    return {
        label: float(response[design[:, j] > 0].mean() - response[design[:, j] < 0].mean())
        for j, label in enumerate(labels)
    }


def screening_anova(
    design: np.ndarray, response: np.ndarray, labels: Sequence[str], factors: Sequence[str]
) -> list[dict]:
    """Main-effect ANOVA of a two-level design (e.g. Plackett-Burman) with optional centre runs.

    Columns of `design` are named by `labels`; those in `factors` enter the model, the others
    (dummy columns) and any replication are left to the residual. Rows: Model, each factor,
    Curvature (when there are centre runs), Residual, Cor Total. Each factor's SS is its partial
    (extra) sum of squares; in an orthogonal design it equals (sum x*y)^2 / n_factorial. The
    Curvature SS is that of a centre-run indicator, n_f n_c (ybar_f - ybar_c)^2 / (n_f + n_c).
    """
    design, response = _checked_data(design, response, labels)
    labels = list(labels)
    unknown = [f for f in factors if f not in labels]
    if unknown or not factors:
        raise ValueError(f"factors must be a non-empty subset of the design labels {list(labels)}, got {list(factors)}")
    levels = np.round(design)
    if not (np.allclose(design, levels, rtol=0, atol=1e-9) and np.all(np.isin(levels, (-1.0, 0.0, 1.0)))):
        raise ValueError("screening ANOVA needs a two-level design: coded entries must be -1, +1 or 0 (centre)")
    design = levels
    is_center = np.all(design == 0, axis=1)
    if not np.all(is_center | np.all(design != 0, axis=1)):
        raise ValueError("each run must be either factorial (all entries +/-1) or a centre run (all 0)")
    n_center = int(is_center.sum())
    columns = [design[:, labels.index(f)] for f in factors]
    names = list(factors)
    if n_center:
        columns.append(is_center.astype(float))
        names.append("Curvature")
    x = np.column_stack([np.ones(len(response))] + columns)
    _check_run_count(len(response), x.shape[1], "the screening model (intercept, factors, curvature)")
    full = sm.OLS(response, x).fit()
    df_res = len(response) - x.shape[1]
    ms_res = full.ssr / df_res
    factor_columns = list(range(1, len(factors) + 1))
    rows = [_anova_row("Model", _extra_ss(response, x, factor_columns, full.ssr), len(factors), ms_res, df_res)]
    for j, name in enumerate(names, start=1):
        rows.append(_anova_row(name, _extra_ss(response, x, [j], full.ssr), 1, ms_res, df_res))
    rows.append(_anova_row("Residual", full.ssr, df_res))
    rows.append(_anova_row("Cor Total", _corrected_total(response), len(response) - 1))
    return rows


@dataclass(frozen=True, eq=False)
class ResponseSurface:
    """Least-squares polynomial in coded units with its ANOVA and fit statistics."""

    labels: tuple[str, ...]
    terms: tuple[Term, ...]
    design: np.ndarray
    response: np.ndarray
    coefficients: np.ndarray
    """Coded-unit coefficients, intercept first, then one per term."""
    anova: list[dict]
    summary: dict
    """r2, r2_adj, r2_pred, press, cv_pct, lack_of_fit_p, adeq_precision, std_dev, mean, residual_df."""

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(term_name(t, self.labels) for t in self.terms)

    @property
    def coded_coefficients(self) -> dict[str, float]:
        """Coefficients in coded units by term name, "Intercept" first."""
        return dict(zip(("Intercept",) + self.term_names, map(float, self.coefficients)))

    def predict(self, coded: np.ndarray) -> np.ndarray:
        """Predicted response at coded points, shape (point_count,)."""
        coded = np.atleast_2d(np.asarray(coded, dtype=float))
        if coded.shape[1] != len(self.labels):
            raise ValueError(
                f"expected {len(self.labels)} coded columns ({', '.join(self.labels)}), got {coded.shape[1]}"
            )
        return model_matrix(coded, self.terms) @ self.coefficients

    def gradient(self, point: np.ndarray) -> np.ndarray:
        """Gradient of the prediction with respect to the coded factors at one point, shape (factor_count,)."""
        point = np.asarray(point, dtype=float)
        gradient = np.zeros(len(self.labels))
        for coefficient, term in zip(self.coefficients[1:], self.terms):
            for position, i in enumerate(term):
                gradient[i] += coefficient * np.prod(point[list(term[:position] + term[position + 1 :])])
        return gradient


def fit_response_surface(
    design: np.ndarray, response: np.ndarray, labels: Sequence[str], terms: Sequence[Term] | None = None
) -> ResponseSurface:
    """Fit a polynomial (default: full quadratic) in coded units and build its ANOVA.

    Each term's sum of squares is partial (Type III, as Design-Expert reports it): the increase in
    the residual SS when that term alone is dropped from the fitted model, so term SS need not sum
    to the Model SS unless the design is orthogonal for those terms. Lack of Fit and Pure Error
    rows appear when replicated runs leave pure-error and lack-of-fit degrees of freedom.
    Predicted R^2 is 1 - PRESS / SS_total (None when a run has leverage 1); C.V. % is
    100 sqrt(MS_res) / mean(y); adequate precision is (max yhat - min yhat) / sqrt(p MS_res / n)
    over the design runs (Design-Expert's definition).
    """
    design, response = _checked_data(design, response, labels)
    labels = tuple(labels)
    terms = quadratic_terms(len(labels)) if terms is None else tuple(tuple(t) for t in terms)
    _check_terms(terms, len(labels))
    x = model_matrix(design, terms)
    n, p = x.shape
    term_list = ", ".join(term_name(t, labels) for t in terms)
    _check_run_count(n, p, f"the model ({p} coefficients: intercept + {term_list})")
    rank = np.linalg.matrix_rank(x)
    if rank < p:
        raise ValueError(f"model terms are aliased in this design: model matrix rank {rank} < {p} coefficients")
    fit = sm.OLS(response, x).fit()
    sse, df_res = float(fit.ssr), n - p
    ms_res = sse / df_res
    ss_total = _corrected_total(response)
    rows = [_anova_row("Model", ss_total - sse, p - 1, ms_res, df_res)]
    for j, term in enumerate(terms, start=1):
        rows.append(_anova_row(term_name(term, labels), _extra_ss(response, x, [j], sse), 1, ms_res, df_res))
    rows.append(_anova_row("Residual", sse, df_res))
    ss_pe, df_pe = _pure_error(design, response)
    lack_of_fit_p = None
    if df_pe > 0 and df_res - df_pe > 0:
        lof = _anova_row("Lack of Fit", sse - ss_pe, df_res - df_pe, ss_pe / df_pe, df_pe)
        rows += [lof, _anova_row("Pure Error", ss_pe, df_pe)]
        lack_of_fit_p = lof["p_value"]
    rows.append(_anova_row("Cor Total", ss_total, n - 1))
    leverage = fit.get_influence().hat_matrix_diag
    press = None if np.any(leverage > 1 - 1e-10) else float(np.sum((fit.resid / (1 - leverage)) ** 2))
    fitted = fit.fittedvalues
    summary = {
        "r2": 1 - sse / ss_total,
        "r2_adj": 1 - ms_res / (ss_total / (n - 1)),
        "r2_pred": None if press is None else 1 - press / ss_total,
        "press": press,
        "cv_pct": 100 * math.sqrt(ms_res) / float(response.mean()),
        "lack_of_fit_p": lack_of_fit_p,
        "adeq_precision": float((fitted.max() - fitted.min()) / math.sqrt(p * ms_res / n)) if ms_res > 0 else None,
        "std_dev": math.sqrt(ms_res),
        "mean": float(response.mean()),
        "residual_df": df_res,
    }
    return ResponseSurface(labels, terms, design, response, np.asarray(fit.params), rows, summary)


def reduce_by_significance(surface: ResponseSurface, alpha: float = 0.05) -> ResponseSurface:
    """Backward elimination keeping hierarchy: refit without the least significant removable term
    (largest partial p-value above `alpha`) until every removable term has p <= alpha. A term is
    removable when no remaining term contains it (A stays while AD or A2 stays)."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if surface.summary["std_dev"] == 0:
        raise ValueError("significance-based reduction needs a non-zero residual; the fit is exact")
    while surface.terms:
        p_values = {row["source"]: row["p_value"] for row in surface.anova}
        removable = [t for t in surface.terms if not any(_contains(u, t) for u in surface.terms if u != t)]
        worst = max(removable, key=lambda t: p_values[term_name(t, surface.labels)])
        if p_values[term_name(worst, surface.labels)] <= alpha:
            break
        surface = fit_response_surface(
            surface.design, surface.response, surface.labels, [t for t in surface.terms if t != worst]
        )
    return surface


def actual_coefficients(surface: ResponseSurface, space: FactorSpace) -> dict[str, float]:
    """Coefficients of the same polynomial in actual units, by expanding x = (a - c) / h.

    Uses each factor's affine map through its +/-1 levels (c = (low + high)/2, h = (high - low)/2);
    tabulated levels beyond +/-1 (such as the paper's rounded axial values) do not enter.
    Term names use the space's factor names in the order of the surface's labels.
    """
    if len(space.factors) != len(surface.labels):
        raise ValueError(f"space has {len(space.factors)} factors, surface has {len(surface.labels)}")
    for f in space.factors:
        if not math.isclose(f.center, f.linear_center, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(f"factor {f.name!r}: centre is not the midpoint, coded -> actual is not affine")
    polynomial: Counter[Term] = Counter()
    for term, coefficient in zip(((),) + surface.terms, surface.coefficients):
        expanded = {(): float(coefficient)}
        for i in term:
            f = space.factors[i]
            expanded = _multiply(expanded, {(i,): 1 / f.half_range, (): -f.linear_center / f.half_range})
        polynomial.update(expanded)
    names = [f.name for f in space.factors]
    order = ((),) + quadratic_terms(len(names))
    return {term_name(t, names): polynomial[t] for t in order if t in polynomial}


def _multiply(left: dict[Term, float], right: dict[Term, float]) -> dict[Term, float]:
    product: Counter[Term] = Counter()
    for t, a in left.items():
        for u, b in right.items():
            product[tuple(sorted(t + u))] += a * b
    return dict(product)


@dataclass(frozen=True)
class CodedRegion:
    """Search region in coded units: the box |x_i| <= radius or the ball |x| <= radius.

    The default is the factorial cube |x_i| <= 1; pass radius=alpha to search out to the axial runs.
    """

    shape: Literal["box", "sphere"] = "box"
    radius: float = 1.0

    def __post_init__(self) -> None:
        if self.shape not in ("box", "sphere"):
            raise ValueError(f"region shape must be 'box' or 'sphere', got {self.shape!r}")
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"region radius must be positive and finite, got {self.radius}")

    def describe(self) -> str:
        return f"|x_i| <= {self.radius:g} (box)" if self.shape == "box" else f"|x| <= {self.radius:g} (sphere)"

    def sample(self, count: int, n_factors: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform random points in the region, shape (count, n_factors)."""
        if self.shape == "box":
            return rng.uniform(-self.radius, self.radius, size=(count, n_factors))
        direction = rng.standard_normal((count, n_factors))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        return direction * self.radius * rng.uniform(size=(count, 1)) ** (1 / n_factors)

    def scipy_limits(self, n_factors: int) -> dict:
        """Bounds or constraints for ``scipy.optimize.minimize(method="SLSQP")``."""
        if self.shape == "box":
            return {"bounds": [(-self.radius, self.radius)] * n_factors}
        return {"constraints": [{"type": "ineq", "fun": lambda x: self.radius**2 - x @ x, "jac": lambda x: -2 * x}]}


@dataclass(frozen=True, eq=False)
class TargetSolution:
    """Coded setting closest to the centre among those whose prediction equals the target."""

    coded: np.ndarray
    predicted: float
    distance_from_center: float
    reachable: tuple[float, float]
    region: str


_SEARCH_STARTS = 24
_SEARCH_SEED = 0


def reachable_interval(surface: ResponseSurface, region: CodedRegion = CodedRegion()) -> tuple[float, float]:
    """(min, max) of the predicted response over the region, by multi-start SLSQP."""
    return tuple(float(surface.predict(x)[0]) for x in _extreme_points(surface, region))


def solve_for_target(
    surface: ResponseSurface, target: float, region: CodedRegion = CodedRegion()
) -> TargetSolution:
    """Setting inside `region` with predicted response equal to `target`, closest to the centre.

    Minimising (yhat - target)^2 has a whole level set of zero-residual solutions when the target
    is reachable; the tie is broken by minimising |x| subject to yhat(x) = target (multi-start
    SLSQP, seeded with a root on the segment between the region's minimiser and maximiser, which
    always exists for a reachable target because the region is convex).

    Raises ValueError, naming the reachable interval, when the target lies outside it.
    """
    if not math.isfinite(target):
        raise ValueError(f"target must be finite, got {target}")
    k = len(surface.labels)
    low_point, high_point = _extreme_points(surface, region)
    low, high = float(surface.predict(low_point)[0]), float(surface.predict(high_point)[0])
    tolerance = 1e-9 * max(1.0, abs(target))
    if not low - tolerance <= target <= high + tolerance:
        raise ValueError(
            f"target {target:g} is unreachable in the region {region.describe()}: "
            f"the predicted response spans [{low:.4g}, {high:.4g}]"
        )

    def residual(x: np.ndarray) -> float:
        return float(surface.predict(x)[0]) - target

    if target <= low:
        root = low_point
    elif target >= high:
        root = high_point
    else:
        segment = high_point - low_point
        root = low_point + optimize.brentq(lambda s: residual(low_point + s * segment), 0.0, 1.0, xtol=1e-14) * segment
    candidates = [root]
    starts = [root, np.zeros(k)] + list(region.sample(_SEARCH_STARTS, k, np.random.default_rng(_SEARCH_SEED)))
    limits = region.scipy_limits(k)
    constraints = list(limits.pop("constraints", [])) + [{"type": "eq", "fun": residual, "jac": surface.gradient}]
    for start in starts:
        result = optimize.minimize(
            lambda x: x @ x, start, jac=lambda x: 2 * x, method="SLSQP", constraints=constraints,
            options={"ftol": 1e-12}, **limits,
        )
        if abs(residual(result.x)) <= 1e-7 * max(1.0, abs(target)) and _inside(region, result.x):
            candidates.append(result.x)
    best = min(candidates, key=lambda x: float(x @ x))
    predicted = float(surface.predict(best)[0])
    return TargetSolution(best, predicted, float(np.linalg.norm(best)), (low, high), region.describe())


def target_level_set(
    surface: ResponseSurface,
    target: float,
    tolerance: float,
    region: CodedRegion = CodedRegion(),
    sample_count: int = 20000,
    seed: int = 0,
) -> np.ndarray:
    """Coded points, uniformly sampled in `region`, whose prediction is within `tolerance` of
    `target`, shape (match_count, factor_count); empty when none match. A spread of matches over
    the region shows that the target does not identify a unique setting."""
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be positive, got {tolerance}")
    points = region.sample(sample_count, len(surface.labels), np.random.default_rng(seed))
    return points[np.abs(surface.predict(points) - target) < tolerance]


def _extreme_points(surface: ResponseSurface, region: CodedRegion) -> tuple[np.ndarray, np.ndarray]:
    k = len(surface.labels)
    rng = np.random.default_rng(_SEARCH_SEED)
    starts = np.vstack([np.zeros(k), region.sample(_SEARCH_STARTS, k, rng)])
    limits = region.scipy_limits(k)
    extremes = []
    for sign in (1.0, -1.0):
        results = [
            optimize.minimize(
                lambda x: sign * surface.predict(x)[0], s, jac=lambda x: sign * surface.gradient(x),
                method="SLSQP", options={"ftol": 1e-12}, **limits,
            )
            for s in starts
        ]
        points = [r.x for r in results if _inside(region, r.x)] + list(starts)
        extremes.append(min(points, key=lambda x: sign * surface.predict(x)[0]))
    return extremes[0], extremes[1]


def _inside(region: CodedRegion, x: np.ndarray) -> bool:
    slack = 1e-9 * region.radius
    size = np.max(np.abs(x)) if region.shape == "box" else np.linalg.norm(x)
    return bool(size <= region.radius + slack)


def _checked_data(design: np.ndarray, response: np.ndarray, labels: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    design = np.asarray(design, dtype=float)
    response = np.asarray(response, dtype=float)
    if design.ndim != 2 or response.ndim != 1 or len(design) != len(response):
        raise ValueError(
            "design must be (run_count, factor_count) and response (run_count,), "
            f"got {design.shape}, {response.shape}"
        )
    if design.shape[1] != len(labels) or len(set(labels)) != len(labels):
        raise ValueError(f"need {design.shape[1]} unique labels for the design columns, got {list(labels)}")
    if not (np.all(np.isfinite(design)) and np.all(np.isfinite(response))):
        raise ValueError("design and response must be finite")
    return design, response


def _check_terms(terms: Sequence[Term], n_factors: int) -> None:
    allowed = set(quadratic_terms(n_factors))
    bad = [t for t in terms if t not in allowed]
    if bad or len(set(terms)) != len(terms):
        raise ValueError(
            f"terms must be distinct first- or second-order terms of {n_factors} factors, got {list(terms)}"
        )


def _check_run_count(run_count: int, coefficient_count: int, model: str) -> None:
    if run_count <= coefficient_count:
        raise ValueError(
            f"{run_count} runs cannot fit {model} with a residual: needs at least {coefficient_count + 1} runs"
        )


def _contains(outer: Term, inner: Term) -> bool:
    return not Counter(inner) - Counter(outer)


def _extra_ss(response: np.ndarray, x: np.ndarray, dropped: Sequence[int], sse_full: float) -> float:
    reduced = np.delete(x, list(dropped), axis=1)
    return max(0.0, float(sm.OLS(response, reduced).fit().ssr - sse_full))


def _corrected_total(response: np.ndarray) -> float:
    return float(np.sum((response - response.mean()) ** 2))


def _pure_error(design: np.ndarray, response: np.ndarray) -> tuple[float, int]:
    """Within-group SS and df over groups of identical design rows."""
    _, group = np.unique(np.round(design, 9), axis=0, return_inverse=True)
    group = group.ravel()
    ss = sum(float(np.sum((response[group == g] - response[group == g].mean()) ** 2)) for g in np.unique(group))
    return ss, len(response) - len(np.unique(group))


def _anova_row(
    source: str, ss: float, df: int, ms_denominator: float | None = None, df_denominator: int | None = None
) -> dict:
    ss = float(ss)
    ms = ss / df if df > 0 else None
    f_value = p_value = None
    if ms is not None and ms_denominator is not None and ms_denominator > 0:
        f_value = float(ms / ms_denominator)
        p_value = float(stats.f.sf(f_value, df, df_denominator))
    return {
        "source": source, "sum_of_squares": ss, "df": int(df), "mean_square": ms, "f_value": f_value, "p_value": p_value
    }

"""The calibration target -- a measurement with its own uncertainty -- and the verification statement.

A target is one row of a measured-data file, in the format the diagnosis reads
(:mod:`fjfsim.runs.measured`: scene, conditions, observable, mean, SD of one repeat, n repeats,
provenance; the shipped ``paper`` is the paper's 29.85 deg, n = 3, with an SD the paper does
not give: assumed, and labelled so in the file and in every report), plus the acceptance criterion: a
``tolerance`` on the simulated mean and the ``confidence`` with which it must hold.

Verification (:func:`verify`). The m seeds at the calibrated point give a mean ybar and SD s; with
a flat prior the simulated mean mu is ybar + (s / sqrt(m)) t_(m-1) (Student t). The statement is

    P(|mu - T| <= tol)                              (``p_within``), and
    mu in ybar -/+ t_((1+c)/2, m-1) s / sqrt(m)      with confidence c (``interval``).

The calibration is ``met`` when that interval lies inside T -/+ tol -- two one-sided t tests at
level (1 - c)/2 each (TOST, the equivalence test of bioequivalence and of Design-Expert's
confirmation runs) -- and all m runs completed. ``confidence = 0`` is the paper's own rule
|ybar - T| <= tol. Whether met or not, ``tolerance_allowed`` = |ybar - T| + t s / sqrt(m) is the
smallest tolerance these runs support at that confidence: what the noise allows.

Beside it, the comparison with the measurement itself: mu - mu_measured estimated by ybar - T with
standard error sqrt(s^2/m + sd^2/n) and Welch-Satterthwaite degrees of freedom, its confidence
interval and two-sided p value -- whether simulation and test disagree beyond both noises.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import stats

from fjfsim.checks import check_range

OBSERVABLE_DOMAINS = {
    "angle_of_repose_deg": {"low": 0.0, "high": 90.0, "low_open": True, "high_open": True},
    "mass_flow_rate_kg_s": {"low": 0.0, "low_open": True},
}
"""Physically possible values of known observables (check_range arguments)."""

REPORT_CONFIDENCE = 0.9
"""Level of the intervals reported beside the paper's rule (confidence 0), which has none of its own."""
VERIFICATION_POWER = 0.8
"""Chance that a point exactly on target passes, used to size a verification (``seeds_needed``)."""


@dataclass(frozen=True)
class Target:
    """A measured value to calibrate to, and the acceptance criterion of the verification."""

    observable: str
    """Results key of the scene (e.g. ``angle_of_repose_deg``)."""
    value: float
    """Measured mean [observable units]."""
    tolerance: float
    """Accepted |simulated mean - value| [observable units]."""
    sd: float | None = None
    """SD of one repeat of the measurement [observable units]; None: not known."""
    n: int = 1
    """Repeats of the measurement."""
    confidence: float = 0.9
    """Level of the verification statement in [0, 1); 0: the paper's rule |mean - value| <= tolerance."""
    name: str = ""
    scene: str = ""
    conditions: Mapping = field(default_factory=dict)
    provenance: str = ""
    notes: str = ""
    """The file's notes on the row."""
    sd_assumed: bool = False
    """The source gives no SD: ``sd`` is an assumption (the report says so)."""

    def __post_init__(self):
        check_target(self.observable, self.value, self.tolerance)
        check_range("confidence", self.confidence, 0.0, 1.0, high_open=True)
        if self.sd is not None:
            check_range(f"SD of the measurement {self.name or self.observable}", self.sd, 0.0, low_open=True)

    @property
    def standard_error(self) -> float | None:
        """SD of the measured mean, sd / sqrt(n)."""
        return None if self.sd is None else self.sd / math.sqrt(self.n)

    def describe(self) -> str:
        """One line: value, its uncertainty (with the file's notes) and the criterion."""
        spread = ("no SD given" if self.sd is None else
                  f"SD {self.sd:g} of one repeat{' (ASSUMED: the source gives none)' if self.sd_assumed else ''}, "
                  f"n = {self.n}")
        notes = f"; {self.notes}" if self.notes else ""
        rule = (f"|mean - {self.value:g}| <= {self.tolerance:g}" if self.confidence == 0 else
                f"mean within {self.value:g} +/- {self.tolerance:g} with {100 * self.confidence:g} % confidence")
        return f"{self.observable} = {self.value:g} ({spread}{notes}); verified when {rule}"

    def as_dict(self) -> dict:
        return asdict(self) | {"conditions": dict(self.conditions), "standard_error": self.standard_error}


def check_target(observable_key: str, target: float, tolerance: float) -> tuple[float, float]:
    """Check a target and tolerance before any simulation; return them as floats."""
    domain = OBSERVABLE_DOMAINS.get(observable_key, {})
    target = check_range(f"target for {observable_key}", target, **domain)
    tolerance = check_range("tolerance", tolerance, 0.0, low_open=True)
    return target, tolerance


def target_of_measurement(row, tolerance: float, confidence: float) -> Target:
    """A :class:`Target` from one measured row (:class:`fjfsim.runs.measured.MeasuredCondition`)."""
    return Target(row.observable, float(row.mean), float(tolerance), float(row.sd), int(row.n), float(confidence),
                  row.name, row.scene, dict(row.conditions), row.provenance, row.notes, bool(row.sd_assumed))


def load_targets(data: str, tolerance: float | Mapping[str, float] | None, confidence: float,
                 names: Sequence[str] | None = None) -> list[Target]:
    """Targets from a measured-data file, or the name of a shipped one (``fjfsim/data/measured/<name>.yaml``).

    ``tolerance`` is one number for every row, one per row name, or None: each row's standard error
    (sd / sqrt(n)); ``names`` picks rows (default: all)."""
    from fjfsim.runs.measured import load_dataset

    dataset = load_dataset(measured_data_path(data))
    rows = {r.name: r for r in dataset.rows}
    chosen = list(rows) if names is None else list(names)
    unknown = [n for n in chosen if n not in rows]
    if unknown:
        raise KeyError(f"measured-data file {dataset.source} has no measurement(s) {unknown}; it holds {list(rows)}")
    if tolerance is None:
        tolerances = {n: rows[n].standard_error for n in chosen}
    else:
        tolerances = tolerance if isinstance(tolerance, Mapping) else {n: tolerance for n in chosen}
    missing = [n for n in chosen if n not in tolerances]
    if missing:
        raise KeyError(f"no tolerance for measurement(s) {missing}")
    return [target_of_measurement(rows[n], tolerances[n], confidence) for n in chosen]


def measured_data_path(data: str):
    """A measured-data file: the path if it exists, else the shipped one of that name."""
    from pathlib import Path

    from fjfsim.shipped import measured_data

    path = Path(str(data))
    return path if path.exists() else measured_data(str(data)) or path


# -- the verification statement --------------------------------------------------------------------


def verify(values: Sequence[float], target: Target) -> dict:
    """The verification statement of runs ``values`` at one point (see the module docstring)."""
    values = np.asarray(values, dtype=float)
    ok = values[np.isfinite(values)]
    m = len(ok)
    if m < 2:
        raise ValueError(f"a verification needs at least 2 completed runs, got {m}")
    mean, sd = float(ok.mean()), float(ok.std(ddof=1))
    se, dof = sd / math.sqrt(m), m - 1
    error = mean - target.value
    shown = target.confidence or REPORT_CONFIDENCE
    t = float(stats.t.ppf(0.5 + shown / 2, dof))
    bound = abs(error) + float(stats.t.ppf(0.5 + target.confidence / 2, dof)) * se  # = |error| for the paper's rule
    out = {
        "responses": values, "completed": m, "mean": mean, "sd": sd, "se": se, "dof": dof,
        "target": target.value, "tolerance": target.tolerance, "confidence": target.confidence,
        "error": error, "relative_error_pct": 100 * error / target.value,
        "interval_confidence": shown, "interval": [mean - t * se, mean + t * se],
        "p_within": p_within_t(mean, se, dof, target.value, target.tolerance),
        "tolerance_allowed": abs(error) + t * se,
        "met": bool(bound <= target.tolerance and m == len(values)),
    }
    out["statement"] = statement(out)
    out["measurement"] = compare_with_measurement(mean, sd, m, target)
    return out


def p_within_t(mean: float, se: float, dof: int, target: float, tolerance: float) -> float:
    """P(|mu - target| <= tolerance) for mu = mean + se * t_dof."""
    if se == 0:
        return float(abs(mean - target) <= tolerance)
    return float(stats.t.cdf((target + tolerance - mean) / se, dof) - stats.t.cdf((target - tolerance - mean) / se, dof))


def statement(v: Mapping) -> str:
    """The verification in words."""
    head = (f"P(|mean - {v['target']:.4g}| <= {v['tolerance']:g}) = {v['p_within']:.2f} over {v['completed']} seeds "
            f"(mean {v['mean']:.4g}, SD {v['sd']:.3g})")
    within = (f"with {100 * v['interval_confidence']:g} % confidence the mean is within {v['tolerance_allowed']:.3g} of "
              "the target")
    if v["confidence"] == 0:
        rule = f"|mean - target| = {abs(v['error']):.3g} {'<=' if v['met'] else '>'} {v['tolerance']:g} ({within})"
    else:
        rule = f"{within}, {'inside' if v['met'] else 'outside'} the tolerance {v['tolerance']:g}"
    return f"{head}; {rule}: {'met' if v['met'] else 'NOT met'}"


def compare_with_measurement(mean: float, sd: float, m: int, target: Target) -> dict | None:
    """Simulated mean minus measured mean, with both noises (Welch); None without a measured SD."""
    if target.sd is None:
        return None
    a, b = sd**2 / m, target.sd**2 / target.n
    se = math.sqrt(a + b)
    denominator = (a**2 / (m - 1) if m > 1 else 0.0) + (b**2 / (target.n - 1) if target.n > 1 else 0.0)
    dof = (a + b) ** 2 / denominator if denominator > 0 else math.inf
    difference = mean - target.value
    level = target.confidence or REPORT_CONFIDENCE
    t = float(stats.t.ppf(0.5 + level / 2, dof)) if math.isfinite(dof) else float(stats.norm.ppf(0.5 + level / 2))
    p = float(2 * stats.t.sf(abs(difference) / se, dof)) if se > 0 else float(difference != 0)
    return {"difference": difference, "se": se, "dof": dof, "p": p,
            "confidence": level, "interval": [difference - t * se, difference + t * se],
            "tolerance_allowed": abs(difference) + t * se, "measured_sd": target.sd, "measured_n": target.n,
            "notes": target.notes}


# -- sizing a verification -------------------------------------------------------------------------


def effective_tolerance(tolerance: float, confidence: float, noise_sd: float, seeds: int) -> float:
    """The bound on |mean of ``seeds`` runs - target| that passes when the runs' SD equals ``noise_sd``:
    tolerance - t_((1+c)/2, seeds-1) noise_sd / sqrt(seeds) (may be negative: cannot pass)."""
    t = float(stats.t.ppf(0.5 + confidence / 2, max(seeds - 1, 1)))
    return tolerance - t * noise_sd / math.sqrt(seeds)


def pass_probability_on_target(tolerance: float, confidence: float, noise_sd: float, seeds: int) -> float:
    """P(a verification of ``seeds`` runs passes) at a point whose true mean is the target:
    2 Phi(sqrt(m) tol_eff / sigma) - 1 with tol_eff = :func:`effective_tolerance` (0 if negative)."""
    bound = effective_tolerance(tolerance, confidence, noise_sd, seeds)
    if bound <= 0:
        return 0.0
    if noise_sd <= 0:
        return 1.0
    return float(2 * stats.norm.cdf(math.sqrt(seeds) * bound / noise_sd) - 1)


def achievable_tolerance(confidence: float, noise_sd: float, seeds: int, power: float = VERIFICATION_POWER) -> float:
    """The smallest tolerance that a verification of ``seeds`` runs passes with probability ``power`` at a point
    on target, given the seed-to-seed SD ``noise_sd``: (t_((1+c)/2, seeds-1) + z_((1+power)/2)) noise_sd /
    sqrt(seeds) (the inverse of :func:`pass_probability_on_target` in the tolerance)."""
    t = float(stats.t.ppf(0.5 + confidence / 2, max(seeds - 1, 1)))
    z = float(stats.norm.ppf(0.5 + power / 2))
    return (t + z) * noise_sd / math.sqrt(seeds)


def seeds_needed(tolerance: float, confidence: float, noise_sd: float, maximum: int,
                 power: float = VERIFICATION_POWER) -> int | None:
    """Fewest seeds (>= 2) whose verification passes with probability >= ``power`` at a point on
    target, given the seed-to-seed SD ``noise_sd``; None if more than ``maximum`` would be needed."""
    for m in range(2, int(maximum) + 1):
        if pass_probability_on_target(tolerance, confidence, noise_sd, m) >= power:
            return m
    return None


# -- what can be shown, before any simulation ------------------------------------------------------

SEED_SD_ESTIMATES = {
    ("repose", "angle_of_repose_deg"): (1.8, "the default 2000-fruit heap at fjfsim 0.3's default step: 10 seeds, "
                                             "1.79 deg (docs/measurement.md, 2026-12-24; round two's engine: 2.2)"),
}
"""Seed-to-seed SDs measured on a scene's default configuration [observable units], with where they come from:
the pre-flight's estimate when ``calibration.seed_sd`` is not given."""

PREFLIGHT_SEEDS = (5, 10, 20, 40)
"""Verification sizes the pre-flight tabulates (besides the largest allowed)."""


def preflight(target: Target, seed_sd: float, max_seeds: int, seed_sd_source: str = "") -> dict:
    """What a verification of at most ``max_seeds`` seeds can show, before any simulation, from the heap's
    seed-to-seed SD ``seed_sd`` and the target's own SD.

    Per verification size N: ``tolerance_verifiable``, the smallest tolerance on |simulated mean - target| that a
    point on target passes with probability VERIFICATION_POWER (:func:`achievable_tolerance`); and
    ``tolerance_against_measurement``, the same for the simulated mean against the *true* measured mean, whose
    SE is sqrt(seed_sd^2 / N + sd^2 / n): (t_((1+c)/2, dof) + z_((1+power)/2)) SE with dof = min(N, n) - 1 (the
    smaller sample's, conservative beside Welch's, and never below its limit for N -> infinity, the
    ``measurement_floor``); None without a measured SD. ``verifiable``: the target's tolerance is at least the
    smallest verifiable with ``max_seeds``. A target without an SD is refused unless ``sd_assumed``
    (a ValueError naming the measurement)."""
    if target.sd is None and not target.sd_assumed:
        raise ValueError(f"measurement {target.name or target.observable} gives no SD: give the SD of one repeat "
                         "(sd), or, where the source gives none, an assumed one with sd_assumed: true")
    check_range("calibration.seed_sd", seed_sd, 0.0, low_open=True)  # the seed-to-seed SD of the observable
    level = target.confidence or REPORT_CONFIDENCE
    z = float(stats.norm.ppf(0.5 + VERIFICATION_POWER / 2))

    def against_measurement(n_seeds: int) -> float | None:
        if target.sd is None:
            return None
        dof = max(min(n_seeds, target.n) - 1, 1)  # the smaller sample's: conservative, and falls with n_seeds
        return (float(stats.t.ppf(0.5 + level / 2, dof)) + z) * math.sqrt(seed_sd**2 / n_seeds + target.sd**2 / target.n)

    sizes = sorted({n for n in PREFLIGHT_SEEDS if n < max_seeds} | {int(max_seeds)})
    rows = [{"seeds": n, "tolerance_verifiable": achievable_tolerance(target.confidence, seed_sd, n),
             "tolerance_against_measurement": against_measurement(n)} for n in sizes]
    smallest = rows[-1]["tolerance_verifiable"]
    needed = seeds_needed(target.tolerance, target.confidence, seed_sd, max_seeds)
    floor = None if target.sd is None else (float(stats.t.ppf(0.5 + level / 2, max(target.n - 1, 1))) + z) * (
        target.standard_error)
    rule = (f"at {100 * target.confidence:g} % confidence" if target.confidence else "by the paper's rule")
    statement = (f"with at most {max_seeds} seeds at a seed-to-seed SD of {seed_sd:.3g}"
                 f"{f' ({seed_sd_source})' if seed_sd_source else ''}, the smallest tolerance a point on target "
                 f"verifies {rule} with probability {VERIFICATION_POWER:g} is {smallest:.3g}: the tolerance "
                 f"{target.tolerance:g} " + (f"needs {needed} seeds" if needed else "CANNOT be verified"))
    if floor is not None:
        statement += (f"; against the true measured mean (SD {target.sd:g}{' ASSUMED' if target.sd_assumed else ''}, "
                      f"n = {target.n}) no number of seeds supports less than {floor:.3g}")
    else:
        statement += "; the measurement gives no SD (sd_assumed): how close the simulation is to the true value is not stated"
    return {"seed_sd": seed_sd, "seed_sd_source": seed_sd_source, "confidence": target.confidence,
            "power": VERIFICATION_POWER, "max_seeds": int(max_seeds), "rows": rows,
            "smallest_tolerance": smallest, "seeds_needed": needed, "verifiable": needed is not None,
            "measurement_floor": floor, "statement": statement}

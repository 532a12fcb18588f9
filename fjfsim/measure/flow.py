"""Outlet mass flow rate of fruit leaving the inclined guide groove (Shi et al. 2022, 3.2.2).

Fruit leave the groove through its outlet cross-section. Each fruit that crosses the outlet plane
is one *crossing event* (a time [s] and the fruit's mass [kg]); :class:`OutletCrossingDetector`
and :func:`detect_outlet_crossings` find the events in successive snapshots of the clump
positions, and :func:`mass_flow_rate` turns them into a flow rate:

* the cumulative discharged mass m(t) is a step curve through the events;
* the *steady window* runs from the event at which m reaches 10 % of the total discharged mass to
  the event at which it reaches 90 % (``window_fractions``). This cuts off the start-up, while
  the first fruit arrive and the stream builds up, and the tail, while the groove drains, using
  only the shape of m(t): no rate threshold, no smoothing, the same rule for any incline and
  feed rate. A start-up or tail holding more than 10 % of the mass would need larger fractions;
  a record that ends in steady flow loses only a part of its steady flow.
* the mass flow rate is the slope of the least-squares line through the events (t, m) in the
  window;
* its unsteadiness is the standard deviation (ddof = 1) of the mean rates in
  ``sub_window_count`` consecutive sub-windows of equal duration (mass crossing in a sub-window /
  its duration). It measures how steady the stream is, not the uncertainty of the mean rate
  (about ``rate_sd_kg_s / sqrt(sub_window_count)``).
"""

from dataclasses import dataclass

import numpy as np

DEFAULT_WINDOW_FRACTIONS = (0.1, 0.9)
DEFAULT_SUB_WINDOW_COUNT = 5


@dataclass(frozen=True)
class OutletCrossings:
    """Crossing events in time order: ``time_s`` [s], ``mass_kg`` [kg] and the index of the clump
    in the snapshots, ``clump_index``; each of shape (events,)."""

    time_s: np.ndarray
    mass_kg: np.ndarray
    clump_index: np.ndarray


@dataclass(frozen=True)
class MassFlowRate:
    """Mass flow rate over the steady window of a discharge.

    ``mass_flow_rate_kg_s`` is the fitted slope [kg/s]; ``window_s`` the steady window (start, end)
    [s]; ``rate_sd_kg_s`` the standard deviation of ``sub_window_rates_kg_s`` [kg/s];
    ``n_fruit`` the number of fruit discharged in the whole record and ``n_fruit_in_window``
    those fitted. ``curve_time_s`` and ``curve_mass_kg`` are the cumulative discharged mass curve
    (mass after each event), shape (n_fruit,).
    """

    mass_flow_rate_kg_s: float
    window_s: tuple
    rate_sd_kg_s: float
    sub_window_rates_kg_s: np.ndarray
    n_fruit: int
    n_fruit_in_window: int
    discharged_mass_kg: float
    curve_time_s: np.ndarray
    curve_mass_kg: np.ndarray


def discharge_curve(crossing_times_s, crossing_masses_kg) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative discharged mass: event times sorted [s] and the mass discharged up to and
    including each event [kg], both of shape (events,)."""
    times = np.asarray(crossing_times_s, dtype=np.float64)
    masses = np.asarray(crossing_masses_kg, dtype=np.float64)
    if times.ndim != 1 or masses.shape != times.shape:
        raise ValueError(
            f"crossing_times_s and crossing_masses_kg must be 1-D of equal length, got "
            f"{times.shape} and {masses.shape}"
        )
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(masses))):
        raise ValueError("crossing times and masses must be finite")
    if np.any(masses <= 0.0):
        raise ValueError("crossing_masses_kg must be > 0")
    order = np.argsort(times, kind="stable")
    return times[order], np.cumsum(masses[order])


def mass_flow_rate(
    crossing_times_s,
    crossing_masses_kg,
    window_fractions=DEFAULT_WINDOW_FRACTIONS,
    sub_window_count: int = DEFAULT_SUB_WINDOW_COUNT,
) -> MassFlowRate:
    """Mass flow rate [kg/s] of a discharge from its outlet crossing events (method: module doc).

    Args:
        crossing_times_s: time each fruit crossed the outlet [s], shape (events,).
        crossing_masses_kg: mass of each fruit [kg], shape (events,).
        window_fractions: fractions of the total discharged mass that open and close the
            steady window.
        sub_window_count: number of equal sub-windows for the rate standard deviation (>= 2).
    """
    low, high = window_fractions
    if not 0.0 <= low < high <= 1.0:
        raise ValueError(
            f"window_fractions must satisfy 0 <= low < high <= 1, got {window_fractions}"
        )
    if sub_window_count < 2:
        raise ValueError(f"sub_window_count must be >= 2, got {sub_window_count}")
    times, cumulative = discharge_curve(crossing_times_s, crossing_masses_kg)
    if times.shape[0] == 0:
        raise ValueError("no crossing events")
    total = cumulative[-1]
    first = int(np.searchsorted(cumulative, low * total))
    last = int(np.searchsorted(cumulative, high * total))
    in_window = slice(first, last + 1)
    window_times, window_mass = times[in_window], cumulative[in_window]
    start, end = float(times[first]), float(times[last])
    if window_times.shape[0] < 3 or end <= start:
        raise ValueError(
            f"only {window_times.shape[0]} crossing events in the steady window; need at least 3 "
            "at distinct times"
        )
    rate, _ = np.polyfit(window_times, window_mass, 1)

    edges = np.linspace(start, end, sub_window_count + 1)
    mass_at_edges = cumulative[np.searchsorted(times, edges, side="right") - 1]  # step curve
    sub_window_rates = np.diff(mass_at_edges) / np.diff(edges)
    return MassFlowRate(
        mass_flow_rate_kg_s=float(rate),
        window_s=(start, end),
        rate_sd_kg_s=float(np.std(sub_window_rates, ddof=1)),
        sub_window_rates_kg_s=sub_window_rates,
        n_fruit=int(times.shape[0]),
        n_fruit_in_window=int(window_times.shape[0]),
        discharged_mass_kg=float(total),
        curve_time_s=times,
        curve_mass_kg=cumulative,
    )


class OutletCrossingDetector:
    """Finds, snapshot by snapshot, the first time each clump crosses the outlet plane.

    The plane passes through ``outlet_point_m`` with unit normal ``outlet_normal`` pointing
    downstream (for the plane x = x_outlet with flow towards +x: point (x_outlet, 0, 0), normal
    (1, 0, 0)). A clump crosses when its signed distance to the plane goes from < 0 in one
    snapshot to >= 0 in the next; the crossing time is interpolated linearly between the two
    snapshots. Each clump is counted once, at its first crossing: fruit bouncing back and across
    again are not counted twice, and fruit already downstream in the first snapshot are never
    counted.

    Args:
        clump_masses_kg: mass of each clump [kg], shape (N,).
        outlet_point_m: a point of the outlet plane [m], shape (3,).
        outlet_normal: downstream normal of the plane, shape (3,) (normalised here).
    """

    def __init__(self, clump_masses_kg, outlet_point_m, outlet_normal=(1.0, 0.0, 0.0)):
        self._masses = np.asarray(clump_masses_kg, dtype=np.float64)
        if self._masses.ndim != 1 or np.any(~(self._masses > 0.0)):
            raise ValueError("clump_masses_kg must be a 1-D array of positive masses")
        self._point = np.asarray(outlet_point_m, dtype=np.float64)
        normal = np.asarray(outlet_normal, dtype=np.float64)
        if self._point.shape != (3,) or normal.shape != (3,) or not np.linalg.norm(normal) > 0.0:
            raise ValueError(
                "outlet_point_m and outlet_normal must be 3-vectors, the normal non-zero"
            )
        self._normal = normal / np.linalg.norm(normal)
        self._crossing_time = np.full(self._masses.shape[0], np.nan)
        self._previous_time = None
        self._previous_distance = None

    def update(self, time_s: float, clump_positions_m) -> None:
        """Add a snapshot: time [s] (increasing) and clump positions [m], shape (N, 3)."""
        positions = np.asarray(clump_positions_m, dtype=np.float64)
        if positions.shape != (self._masses.shape[0], 3):
            raise ValueError(
                f"clump_positions_m must have shape ({self._masses.shape[0]}, 3), "
                f"got {positions.shape}"
            )
        if not np.all(np.isfinite(positions)):
            raise ValueError("clump_positions_m holds non-finite values")
        distance = (positions - self._point) @ self._normal
        if self._previous_time is not None:
            previous = self._previous_time
            if not time_s > previous:
                raise ValueError(f"snapshot times must increase, got {time_s} after {previous}")
            uncounted = np.isnan(self._crossing_time)
            crossed = uncounted & (self._previous_distance < 0.0) & (distance >= 0.0)
            before = self._previous_distance[crossed]
            fraction = -before / (distance[crossed] - before)
            self._crossing_time[crossed] = previous + fraction * (time_s - previous)
        self._previous_time = float(time_s)
        self._previous_distance = distance

    def crossings(self) -> OutletCrossings:
        """The crossing events found so far, in time order."""
        crossed = np.flatnonzero(~np.isnan(self._crossing_time))
        crossed = crossed[np.argsort(self._crossing_time[crossed], kind="stable")]
        return OutletCrossings(
            time_s=self._crossing_time[crossed],
            mass_kg=self._masses[crossed],
            clump_index=crossed,
        )


def detect_outlet_crossings(
    snapshot_times_s,
    clump_positions_m,
    clump_masses_kg,
    outlet_point_m,
    outlet_normal=(1.0, 0.0, 0.0),
) -> OutletCrossings:
    """Crossing events in a stored series of snapshots (rule: :class:`OutletCrossingDetector`).

    Args:
        snapshot_times_s: snapshot times [s], increasing, shape (T,).
        clump_positions_m: clump positions [m], shape (T, N, 3).
        clump_masses_kg: clump masses [kg], shape (N,).
        outlet_point_m, outlet_normal: the outlet plane, as for OutletCrossingDetector.
    """
    times = np.asarray(snapshot_times_s, dtype=np.float64)
    positions = np.asarray(clump_positions_m, dtype=np.float64)
    if times.ndim != 1 or positions.ndim != 3 or positions.shape[0] != times.shape[0]:
        raise ValueError(
            f"snapshot_times_s must be (T,) and clump_positions_m (T, N, 3), got {times.shape} "
            f"and {positions.shape}"
        )
    detector = OutletCrossingDetector(clump_masses_kg, outlet_point_m, outlet_normal)
    for time_s, snapshot in zip(times, positions):
        detector.update(time_s, snapshot)
    return detector.crossings()

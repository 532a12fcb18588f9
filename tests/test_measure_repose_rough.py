"""The angle-of-repose fit window and its uncertainty on rough synthetic heaps (fjfsim.measure.repose).

Heaps: fjfsim.measure.synthetic.rough_heap, dense layers of 8-12 mm spheres under a rough surface
whose trend is known; the outline has 4.1 mm RMS roughness about its fitted line, as the issue's
DEM heaps (4 mm). Each flank is checked against the fit over its *true band*: the columns where the
trend lies between the cut heights, a window that does not depend on the roughness (over 600 cones
it reads 29.90 +- 0.05 deg on a 30 deg cone; docs/measurement.md). Compared flank by flank,
the roughness they share cancels: 16 heaps resolve a rule's bias to about 0.15 deg.
"""

import math

import numpy as np
import pytest

from fjfsim.measure.repose import BAND_FRACTIONS, angle_of_repose, fit_flank
from fjfsim.measure.synthetic import (
    RIM_FOOT_RADIUS_M,
    RIM_FRUIT_RADIUS_RANGE_M,
    RIM_HEAP_HEIGHT_M,
    cone,
    dome,
    heap_with_rim_fruit,
    rough_heap,
    smooth_elliptic_cone,
)

ANGLE_DEG = 30.0
BASE_RADIUS_M = 0.2  # the reference heap: 2000 fruit on a 450 mm disc


def flank_fits(result):
    return [fit for view in result.views for fit in view.flanks]


def true_band_angles(result, trend):
    """Per headline flank: the least-squares angle [deg] over the columns where ``trend(|u|)`` lies
    between that flank's cut heights (and on its side of the crest)."""
    angles = []
    for view in result.views:
        u, z = view.u_m, view.boundary_z_m
        crest_u = u[z == np.nanmax(z)].mean()
        trend_z = trend(np.abs(u))
        for fit, on_side, inward in ((view.left, u < crest_u, 1.0), (view.right, u > crest_u, -1.0)):
            band = on_side & np.isfinite(z) & (trend_z >= fit.toe_cut_m) & (trend_z <= fit.crest_cut_m)
            slope = np.polyfit(u[band], z[band], 1)[0]
            angles.append(math.degrees(math.atan(inward * slope)))
    return np.array(angles)


def assert_windows_inside_the_cuts(result):
    """Every headline window: no fitted point below the toe cut, and the fitted line between the
    cut heights over the window (to a column, for the union of a cycle's windows)."""
    for view in result.views:
        for fit in view.flanks:
            assert fit.z_m.min() >= fit.toe_cut_m
            line = fit.slope * np.array([fit.u_m.min(), fit.u_m.max()]) + fit.intercept_m
            column = abs(fit.slope) * (view.u_m[1] - view.u_m[0])  # a cycle's union: one column more
            assert fit.toe_cut_m - column <= line.min() and line.max() <= fit.crest_cut_m + column


@pytest.fixture(scope="module")
def rough_cones():
    trend = cone(ANGLE_DEG, BASE_RADIUS_M)
    heaps = [angle_of_repose(*rough_heap(seed, trend, 1.1 * BASE_RADIUS_M), center_xy=(0, 0), views=2)
             for seed in range(16)]
    return trend, heaps


def test_rough_cone_reads_its_true_angle_inside_the_cuts(rough_cones):
    # 16 heaps, 64 flanks of 2 deg SD each: the mean angle has a standard error of 0.25 deg, its
    # difference from the true band 0.15 deg. Over 600 heaps (tools/repose_fit_rules.py) this rule
    # reads +0.03 +- 0.06 deg (+0.13 from the true band), every point between the cut heights
    # -1.1 deg, the two-pass rule before this one +0.5 deg, and that one leaves the toe cut.
    trend, heaps = rough_cones
    headline = np.array([result.angle_of_repose_deg for result in heaps])
    assert abs(headline.mean() - ANGLE_DEG) <= 0.3, headline.mean()
    minus_true_band = np.concatenate([result.angles_deg - true_band_angles(result, trend) for result in heaps])
    assert abs(minus_true_band.mean()) <= 0.3, minus_true_band.mean()
    for result in heaps:
        assert_windows_inside_the_cuts(result)


def test_heap_cut_off_at_the_disc_edge_never_fits_the_rim_fruit():
    # The line through the flank reaches the toe cut about 10 mm beyond the heap's foot, over the
    # rim fruit: a window taken from the line alone fits their outline (16-24 mm, below the toe cut).
    trend = cone(ANGLE_DEG, RIM_HEAP_HEIGHT_M / math.tan(math.radians(ANGLE_DEG)))
    heaps = [angle_of_repose(*heap_with_rim_fruit(seed), center_xy=(0, 0), views=2) for seed in range(8)]
    line_over_the_rim = []
    for result in heaps:
        assert_windows_inside_the_cuts(result)
        for fit in flank_fits(result):
            assert fit.toe_cut_m > 2 * RIM_FRUIT_RADIUS_RANGE_M[1]  # the rim fruit lie wholly below the toe cut
            line_over_the_rim.append(abs((fit.toe_cut_m - fit.intercept_m) / fit.slope) > RIM_FOOT_RADIUS_M)
    assert np.mean(line_over_the_rim) >= 0.75  # and mostly under the line's range of u
    # the true band ends where the flank's outline rounds off over its last spheres
    def flank(rho):
        return np.where(rho < RIM_FOOT_RADIUS_M - RIM_FRUIT_RADIUS_RANGE_M[1], trend(rho), -np.inf)

    minus_true_band = np.concatenate([result.angles_deg - true_band_angles(result, flank) for result in heaps])
    assert abs(minus_true_band.mean()) <= 0.3, minus_true_band.mean()
    headline = np.array([result.angle_of_repose_deg for result in heaps])
    assert abs(headline.mean() - ANGLE_DEG) <= 0.6, headline.mean()


DOME = dome(0.1, BASE_RADIUS_M)  # z = H (1 - (rho / R)^3): flat at the crest, 56 deg at the foot


def dome_reference(z_toe, z_crest):
    """The rule on the exact, smooth dome profile, written out: the right-flank angle [deg] at the
    fixed point of "fit the profile where the line lies between the cut heights and the profile
    is not below the toe cut", starting from the line through the profile between the heights."""
    u = np.linspace(0.0, BASE_RADIUS_M, 40_001)
    z = DOME(u)
    slope, intercept = np.polyfit(u[(z >= z_toe) & (z <= z_crest)], z[(z >= z_toe) & (z <= z_crest)], 1)
    for _ in range(100):
        line = slope * u + intercept
        window = (z >= z_toe) & (line >= z_toe) & (line <= z_crest)
        previous = slope
        slope, intercept = np.polyfit(u[window], z[window], 1)
        if abs(slope - previous) < 1e-12:
            break
    return math.degrees(math.atan(-slope))


def test_dome_reads_the_rule_on_its_profile_and_its_band_uncertainty_is_large(rough_cones):
    smooth = angle_of_repose(*rough_heap(0, DOME, BASE_RADIUS_M, roughness_m=0.0), center_xy=(0, 0), views=2)
    height = smooth.heap_height_m
    reference = np.array(
        [[dome_reference(toe * height, (1 - crest) * height) for toe in BAND_FRACTIONS] for crest in BAND_FRACTIONS]
    )
    np.testing.assert_allclose(smooth.band_angles_deg, reference, atol=0.15)
    assert smooth.band_sd_deg == pytest.approx(reference.std(), abs=0.05)  # 1.8 deg
    assert_windows_inside_the_cuts(smooth)
    domes = [angle_of_repose(*rough_heap(seed, DOME, BASE_RADIUS_M), center_xy=(0, 0), views=2) for seed in range(6)]
    for result in domes:
        assert_windows_inside_the_cuts(result)
    dome_band = np.mean([result.band_sd_deg for result in domes])
    cone_band = np.mean([result.band_sd_deg for result in rough_cones[1]])
    assert dome_band > 2.5 * cone_band, (dome_band, cone_band)  # 2.5 and 0.8 deg


def test_a_window_cycle_ends_the_search_and_is_reported():
    # A 0.1 m heap whose left flank has a notch to 5 mm (below the toe cut) at u = -0.07 m and
    # drops 12 mm beyond it: the longest run within the line's range is by turns the part above
    # the notch and the part below it, each line choosing the other.
    u = np.arange(-0.3, 0.3, 0.001) + 0.0005
    z = 0.1 - 0.61 * np.abs(u)
    beyond = u < -0.07
    z[beyond] = 0.1 - 0.61 * 0.07 - 0.012 + 0.45 * (u[beyond] + 0.07)
    z[(u > -0.083) & (u < -0.07)] = 0.005
    z[z < 0.0] = np.nan
    fit = fit_flank(u, z, "left")
    assert not fit.converged and fit.cycle_windows == 2
    assert fit.passes == 5  # the search stops at the repeat, not at MAX_FIT_PASSES
    assert fit.z_m.min() >= fit.toe_cut_m  # the union of the two runs, without the notch
    assert np.any(fit.u_m < -0.083) and np.any(fit.u_m > -0.07)


def test_azimuth_uncertainty_of_an_elliptic_cone_is_the_spread_of_its_closed_form():
    # Semi-axes 0.25 (x) and 0.15 m (y), apex 0.115 m: from azimuth alpha both flanks stand at
    # atan(h / w), w = sqrt(a^2 sin^2 alpha + b^2 cos^2 alpha); a view pair averages alpha, alpha + 90.
    a, b, h = 0.25, 0.15, 0.115
    result = angle_of_repose(*smooth_elliptic_cone((a, b), h), center_xy=(0, 0), views=12)

    def flank_angle(alpha):
        return np.arctan(h / np.hypot(a * np.sin(alpha), b * np.cos(alpha)))

    def pair_angle(alpha):
        return np.degrees(0.5 * (flank_angle(alpha) + flank_angle(alpha + np.pi / 2)))

    np.testing.assert_allclose(result.pair_views_deg, [0, 15, 30, 45, 60, 75])
    expected = pair_angle(np.radians(result.pair_views_deg))
    np.testing.assert_allclose(result.pair_angles_deg, expected, atol=0.12)
    assert result.angle_of_repose_deg == pytest.approx(expected[0], abs=0.05)
    assert result.azimuth_sd_deg == pytest.approx(np.std(expected), abs=0.03)  # 0.68 deg
    assert result.total_sd_deg == pytest.approx(math.hypot(result.azimuth_sd_deg, result.band_sd_deg))

"""The contact law: Warp against its float64 NumPy reference, the step scheme's closed forms, the step correction."""

import math

import numpy as np
import pytest
import warp as wp

from fjfsim.contact import (
    DAMPING_FACTOR,
    HISTORY_DAMPER,
    HISTORY_IMPACT_SPEED,
    HISTORY_IMPULSE,
    HISTORY_RESOLUTION,
    HISTORY_SPRING,
    HISTORY_TANGENTIAL_FORCE,
    RESTITUTION_CORRECTION_B1,
    RESTITUTION_CORRECTION_ZETA,
    ContactLaw,
    PairParameters,
    assemble_contact_law,
    damping_ratio,
    hertz_mindlin_reference,
    hertz_normal_reference,
    impact_restitution_reference,
    normal_impulse_of,
    normal_impulse_reference,
    restitution_correction,
)

LAW = ContactLaw()
HIST = LAW.history_type
contact = assemble_contact_law(LAW)


@wp.kernel
def evaluate_normal_impulse(args: wp.array2d(dtype=float), out: wp.array2d(dtype=float)):
    i = wp.tid()
    j, k = normal_impulse_of(args[i, 0], args[i, 1], args[i, 2], args[i, 3], args[i, 4], args[i, 5], args[i, 6], args[i, 7],
                          args[i, 8])
    out[i, 0] = j
    out[i, 1] = k


def test_normal_impulse_matches_numpy_reference_through_onset_compression_and_separation():
    rng = np.random.default_rng(1)
    n = 600
    E, R, m, dt = rng.uniform(3e5, 2e6, n), rng.uniform(0.004, 0.012, n), rng.uniform(0.002, 0.01, n), 1e-4
    delta = np.where(rng.random(n) < 0.3, rng.uniform(-6e-5, 0.0, n), rng.uniform(0.0, 6e-4, n))  # gaps and overlaps
    u = rng.normal(0, 1.0, n)
    du = rng.normal(0, 0.05, n)
    args = np.column_stack([E, R, m, rng.uniform(0, 0.7, n), delta, u, du, rng.uniform(0, 3e-5, n), np.full(n, dt)])
    out = wp.zeros((n, 2), dtype=float)
    wp.launch(evaluate_normal_impulse, n, inputs=[wp.array(args, dtype=float)], outputs=[out])
    got = out.numpy()
    ref = np.array([normal_impulse_reference(*a) for a in args])
    active = ref[:, 0] != 0.0
    assert (~active).sum() > 30 and (active & (delta < 0)).sum() > 30  # apart, and contacts starting or ending in the step
    np.testing.assert_allclose(got[:, 0], ref[:, 0], rtol=2e-4, atol=1e-6 * np.abs(ref[:, 0]).max())
    np.testing.assert_allclose(got[:, 1], ref[:, 1], rtol=1e-4)


@pytest.mark.quick
def test_static_kick_gives_the_hertz_force_and_no_damping():
    """delta_- = delta_+ (at rest): the discrete gradient of U = 8/15 E* sqrt(R*) delta^(5/2) is F = 4/3 E* sqrt(R*)
    delta^(3/2), the damper's impulse G(delta_+) - G(delta_-) is zero, and the last step's impulse is the fixed point."""
    E, R, m, dt, delta = 6.2e5, 0.008, 0.004, 1e-4, 2e-4
    f_hertz = hertz_normal_reference(E, R, delta)[0]
    j, _ = normal_impulse_reference(E, R, m, 0.5, delta, 0.0, 0.0, f_hertz * dt, dt)
    assert j == pytest.approx(f_hertz * dt, rel=1e-12)
    # from any other starting impulse, the relaxation moves toward the Hertz impulse
    j0, _ = normal_impulse_reference(E, R, m, 0.5, delta, 0.0, 0.0, 0.0, dt)
    assert 0.0 < j0 < f_hertz * dt


@wp.kernel
def evaluate_contact(pairs: PairParameters, args: wp.array2d(dtype=float), vec: wp.array2d(dtype=wp.vec3),
                     history: wp.array(dtype=HIST), force_out: wp.array(dtype=wp.vec3), history_out: wp.array(dtype=HIST)):
    i = wp.tid()
    f, tq, r_i, r_j, h, active, ct = contact(pairs, 0, args[i, 0], args[i, 1], 1.0, 1.0, args[i, 2], vec[i, 0],
                                             vec[i, 1], vec[i, 2], args[i, 4], wp.vec3(0.0), wp.vec3(0.01, 0.0, 0.0),
                                             wp.vec3(0.01, 0.0, 0.0), history[i], args[i, 3])
    force_out[i] = f
    history_out[i] = h


def single_pair(E, G, e, mu, n_params=1):
    p = PairParameters()
    p.young_eff = wp.array([E], dtype=float)
    p.shear_eff = wp.array([G], dtype=float)
    p.damping_ratio = wp.array([damping_ratio(e)], dtype=float)
    b1, b2 = restitution_correction(damping_ratio(e))
    p.damping_b1 = wp.array([b1], dtype=float)
    p.damping_b2 = wp.array([b2], dtype=float)
    p.static_friction = wp.array([mu], dtype=float)
    p.rolling_friction = wp.array([0.0], dtype=float)
    for slot in ("cohesion", "friction", "rolling", "restitution"):
        setattr(p, f"{slot}_parameters", wp.zeros((1, n_params), dtype=float))
    p.n_materials = 1
    return p


def test_warp_law_matches_numpy_reference_sticking_and_sliding():
    """Contacts under way (history kept, step resolution 0 so that the damping ratio is the pair's)."""
    rng = np.random.default_rng(0)
    n = 400
    E, G, e, mu, dt = 6.2e5, 1.0e5, 0.3, 0.4, 1e-4
    normal = rng.normal(size=(n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    radius, mass = rng.uniform(0.004, 0.012, n), rng.uniform(0.002, 0.01, n)
    overlap, velocity = rng.uniform(1e-6, 5e-4, n), rng.normal(0, 0.05, (n, 3))  # at t - dt/2
    change = rng.normal(0, 0.002, (n, 3))  # over the last step
    tangential = rng.normal(0, 3e-5, (n, 3)) * (rng.random((n, 1)) < 0.7)
    impulse = rng.uniform(0, 2e-5, n)
    hist = np.zeros((n, LAW.history_size))
    hist[:, :3] = tangential
    hist[:, HISTORY_IMPACT_SPEED] = 0.5
    hist[:, HISTORY_RESOLUTION] = 0.0
    hist[:, HISTORY_IMPULSE] = impulse
    hist[:, HISTORY_SPRING] = 4.0 / 3.0 * E * np.sqrt(radius)  # kept from the first touch
    hist[:, HISTORY_DAMPER] = DAMPING_FACTOR * np.sqrt(2.0 * E * np.sqrt(radius))  # per sqrt(m*)
    force_last = rng.normal(0, 2e-3, (n, 3)) * (tangential[:, :1] != 0)  # the last step's tangential force [N]
    hist[:, HISTORY_TANGENTIAL_FORCE:HISTORY_TANGENTIAL_FORCE + 3] = force_last
    inverse_mass = 3.5 / mass * rng.uniform(1.0, 2.0, n)  # the contact point's tangential w [1/kg]
    args = np.column_stack([radius, mass, overlap, np.full(n, dt), inverse_mass])
    force, hist_out = wp.zeros(n, dtype=wp.vec3), wp.zeros(n, dtype=HIST)
    wp.launch(evaluate_contact, n, inputs=[single_pair(E, G, e, mu), wp.array(args, dtype=float),
                                          wp.array(np.stack([normal, velocity, change], axis=1), dtype=wp.vec3),
                                          wp.array(hist, dtype=HIST)], outputs=[force, hist_out])
    force, hist_out = force.numpy(), hist_out.numpy()
    sliding = 0

    def ft_ref(f, fn, i):
        return f + fn * normal[i]

    for i in range(n):
        f_ref, h_ref, fn_ref = hertz_mindlin_reference(E, G, damping_ratio(e), mu, radius[i], mass[i], overlap[i],
                                                       normal[i], velocity[i], change[i], tangential[i],
                                                       impulse[i], dt, inverse_mass[i], force_last[i])
        scale = np.abs(f_ref).max() + 1e-6
        np.testing.assert_allclose(force[i], f_ref, atol=5e-4 * scale + 1e-7)  # float32 against float64
        # (float32; the sliding reset -(F + c v) / k cancels two terms of the same size)
        np.testing.assert_allclose(hist_out[i, :3], h_ref, atol=2e-4 * np.abs(h_ref).max() + 1e-10)
        assert hist_out[i, HISTORY_IMPULSE] == pytest.approx(fn_ref * dt, rel=5e-4, abs=1e-12)  # u = v . n in float32
        np.testing.assert_allclose(hist_out[i, HISTORY_TANGENTIAL_FORCE:HISTORY_TANGENTIAL_FORCE + 3], ft_ref(f_ref, fn_ref, i),
                                   atol=5e-4 * scale + 1e-7)  # the tangential force, kept for the next step
        ft = f_ref + fn_ref * normal[i]
        sliding += np.isclose(np.linalg.norm(ft), mu * max(fn_ref, 0), rtol=1e-9)
    assert 50 < sliding < n - 50  # both regimes were exercised


def test_hertz_force_is_the_integral_of_its_stiffness():
    """k_n = dF_n/d delta (Eq. 8 is the derivative of Eq. 3 with exponent 3/2, not 2/3)."""
    E, R = 6.2e5, 0.005
    d, h = np.linspace(1e-5, 1e-3, 50), 1e-9
    _, k = hertz_normal_reference(E, R, d)
    dF = (hertz_normal_reference(E, R, d + h)[0] - hertz_normal_reference(E, R, d - h)[0]) / (2 * h)
    np.testing.assert_allclose(k, dF, rtol=1e-6)


@pytest.mark.parametrize("e, beta", [(1.0, 0.0), (0.5, -0.2155), (0.1, -0.5911)])
@pytest.mark.quick
def test_beta_from_restitution(e, beta):
    """beta = ln e / sqrt(ln^2 e + pi^2) (paper Eq. 7); damping_ratio is -beta."""
    assert -damping_ratio(e) == pytest.approx(beta, abs=1e-4)
    if e < 1:
        assert -damping_ratio(e) == pytest.approx(math.log(e) / math.sqrt(math.log(e) ** 2 + math.pi**2))


PHASES = np.linspace(0.0, 1.0, 5, endpoint=False) + 0.07


@pytest.mark.parametrize("e", [0.01, 0.05, 0.2, 0.5, 0.8, 0.95])
def test_restitution_of_the_step_scheme_is_exact_at_ten_steps_per_contact_for_every_contact_phase(e):
    """The engine's 1D scheme with the step correction returns e within 0.1 % at 10 to 40 steps per contact (0.5 %
    at 8), wherever in a step the bodies meet (the plain scheme scatters by +-5 % at 10 steps); without the correction
    it is off by the tabulated bias, B1 (dt/t_c)^2 + B2 (dt/t_c)^4, as a second-order scheme must be."""
    zeta = damping_ratio(e)
    for steps, tolerance in ((8, 5e-3), (10, 1e-3), (20, 1e-3), (40, 1e-3)):
        worst = max(abs(impact_restitution_reference(zeta, steps, phase) / e - 1.0) for phase in PHASES)
        assert worst < tolerance, (steps, worst)
    raw = [impact_restitution_reference(zeta, 20, phase, corrected=False) for phase in PHASES]
    assert np.ptp(raw) / e < 1e-3  # phase-independent before the correction too
    b1, b2 = restitution_correction(zeta)
    # the bias the correction removes: de/dzeta (B1 / N^2 + B2 / N^4), de/dzeta = -pi e / (1 - zeta^2)^(3/2)
    expected = -math.pi * e / (1 - zeta * zeta) ** 1.5 * (b1 / 20.0**2 + b2 / 20.0**4)
    assert np.mean(raw) - e == pytest.approx(-expected, rel=0.1)


def test_elastic_impact_conserves_energy_at_ten_steps_per_contact():
    """e = 1: the spring's discrete gradient conserves energy; what remains is the O(dt^2) error of the last kick."""
    for phase in PHASES:
        assert impact_restitution_reference(0.0, 10, phase) == pytest.approx(1.0, abs=1e-3)


def test_correction_table_is_the_bias_of_the_scheme():
    """One entry of RESTITUTION_CORRECTION_B1 recomputed: the damping ratio that gives e at N = 8 and 16 steps per
    contact, extrapolated to B1 (tools/restitution_correction.py makes the whole table this way)."""
    from scipy.optimize import brentq

    k = 12
    zeta = RESTITUTION_CORRECTION_ZETA[k]
    e = math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))
    phases = np.linspace(0.0, 1.0, 6, endpoint=False)
    needed = {}
    for n in (8, 16):
        mean_e = lambda z: np.mean([impact_restitution_reference(z, n, p, corrected=False) for p in phases]) - e
        needed[n] = brentq(mean_e, 0.7 * zeta, 1.3 * zeta, xtol=1e-9)
    b1, b2 = np.linalg.solve([[1 / 64, 1 / 64**2], [1 / 256, 1 / 256**2]], [needed[8] - zeta, needed[16] - zeta])
    assert b1 == pytest.approx(RESTITUTION_CORRECTION_B1[k], rel=1e-3)

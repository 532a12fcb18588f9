"""The contact law's closed forms, evaluated by the Warp functions the force kernel calls (fjfsim.contact),
against the formulas of the paper (Shi et al. 2022) written out here -- not a NumPy copy of the law."""

import math

import numpy as np
import warp as wp

from fjfsim.contact import (
    constant_torque_rolling,
    contact_radius,
    damper_scale,
    damping_coefficient,
    hertz_normal,
    hertz_spring,
    mindlin_stiffness,
    mindlin_tangential,
)

wp.config.quiet = True


@wp.kernel
def evaluate_hertz(args: wp.array2d(dtype=float), out: wp.array2d(dtype=float)):
    i = wp.tid()
    young, radius, overlap, shear = args[i, 0], args[i, 1], args[i, 2], args[i, 3]
    a = contact_radius(radius, overlap)
    force, stiffness = hertz_normal(young, a, overlap)
    out[i, 0] = a
    out[i, 1] = force
    out[i, 2] = stiffness
    out[i, 3] = mindlin_stiffness(shear, a)
    out[i, 4] = hertz_spring(young, radius)


@wp.kernel
def evaluate_damping(args: wp.array2d(dtype=float), out: wp.array2d(dtype=float)):
    i = wp.tid()
    out[i, 0] = damping_coefficient(args[i, 0], args[i, 1], args[i, 2])
    out[i, 1] = damper_scale(args[i, 3], args[i, 4], args[i, 2])


@wp.kernel
def evaluate_tangential(history: wp.array(dtype=wp.vec3), vectors: wp.array2d(dtype=wp.vec3),
                        coefficients: wp.array2d(dtype=float), force_out: wp.array(dtype=wp.vec3),
                        history_out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    dt = coefficients[i, 3]
    f, h = mindlin_tangential(history[i], vectors[i, 0] * dt, vectors[i, 1], vectors[i, 2], coefficients[i, 0],
                              coefficients[i, 1], coefficients[i, 2], coefficients[i, 4], dt)
    force_out[i] = f
    history_out[i] = h


@wp.kernel
def evaluate_rolling(params: wp.array2d(dtype=float), arms: wp.array2d(dtype=wp.vec3), loads: wp.array2d(dtype=float),
                     out: wp.array2d(dtype=float)):
    i = wp.tid()
    torque, resist_i, resist_j = constant_torque_rolling(params, 0, loads[i, 0], loads[i, 1], 1.0e4, 0.005, 0.003,
                                                         wp.vec3(0.0, 0.0, 1.0), wp.vec3(0.0, 0.0, 1.0), arms[i, 0],
                                                         arms[i, 1], 1.0e-5)
    out[i, 0] = wp.length(torque)
    out[i, 1] = resist_i
    out[i, 2] = resist_j


def _run(kernel, n, inputs, cols):
    out = wp.zeros((n, cols), dtype=float)
    wp.launch(kernel, n, inputs=[wp.array(np.asarray(a), dtype=float) for a in inputs], outputs=[out])
    return out.numpy().astype(float)


def test_hertz_and_mindlin_stiffness_of_the_kernel_functions_are_the_papers_closed_forms():
    rng = np.random.default_rng(3)
    n = 64
    E, R, d, G = rng.uniform(1e5, 5e7, n), rng.uniform(0.003, 0.02, n), rng.uniform(1e-6, 1e-3, n), rng.uniform(3e4, 2e7, n)
    got = _run(evaluate_hertz, n, [np.column_stack([E, R, d, G])], 5)
    a = np.sqrt(R * d)  # contact radius a = sqrt(R* delta)
    np.testing.assert_allclose(got[:, 0], a, rtol=1e-6)
    np.testing.assert_allclose(got[:, 1], 4.0 / 3.0 * E * np.sqrt(R) * d**1.5, rtol=1e-5)  # Eq. 3: F_n = 4/3 E* R*^1/2 delta^3/2
    np.testing.assert_allclose(got[:, 2], 2.0 * E * np.sqrt(R * d), rtol=1e-5)  # Eq. 8: k_n = 2 E* sqrt(R* delta)
    np.testing.assert_allclose(got[:, 3], 8.0 * G * np.sqrt(R * d), rtol=1e-5)  # Eq. 11: k_t = 8 G* sqrt(R* delta)
    np.testing.assert_allclose(got[:, 4], 4.0 / 3.0 * E * np.sqrt(R), rtol=1e-5)  # C of F = C delta^3/2
    # a gap has no contact area and no stiffness
    gap = _run(evaluate_hertz, 1, [[[1e6, 0.01, -1e-4, 1e5]]], 5)[0]
    assert gap[0] == 0.0 and gap[2] == 0.0 and gap[3] == 0.0


def test_damping_coefficient_of_the_kernel_functions_is_the_papers_closed_form():
    rng = np.random.default_rng(4)
    n = 64
    zeta, k, m = rng.uniform(0.0, 0.9, n), rng.uniform(1e2, 1e6, n), rng.uniform(1e-3, 1e-1, n)
    E, R = rng.uniform(1e5, 5e7, n), rng.uniform(0.003, 0.02, n)
    got = _run(evaluate_damping, n, [np.column_stack([zeta, k, m, E, R])], 2)
    # Eqs. 6, 12: c = 2 sqrt(5/6) (-beta) sqrt(k m*)
    np.testing.assert_allclose(got[:, 0], 2.0 * math.sqrt(5.0 / 6.0) * zeta * np.sqrt(k * m), rtol=1e-5)
    # the damper c = D delta^(1/4): D / (-beta) = 2 sqrt(5/6) sqrt(2 E* sqrt(R*) m*)
    np.testing.assert_allclose(got[:, 1], 2.0 * math.sqrt(5.0 / 6.0) * np.sqrt(2.0 * E * np.sqrt(R) * m), rtol=1e-5)


def test_mindlin_spring_sticks_below_the_coulomb_cap_and_slides_at_it():
    """delta_t(t_n) = delta_t(t_n-1) + v_t- dt (v_t- the slip at t_n - dt/2), spring S = -k_t delta_t; the dashpot at
    the kick's mean slip v_mid = v_t,n + w (F_t - F_last) dt / 2 (v_t,n the slip predicted at t_n, w the contact
    point's inverse tangential mass, F_last the last step's force), so F_t = S - c_t v_mid; past mu F_n the force
    is capped along the trial force and the spring holds it, delta_t = -(F_t + c_t v_mid) / k_t. At rest (v = 0,
    F_last = S) the force is the spring's."""
    dt, kt, ct, w = 1e-4, 2.0e4, 3.0, 700.0  # c_t w dt / 2 = 0.105: the implicit part matters
    slip_half = np.array([[0.015, 0.004, 0.0], [0.03, 0.0, 0.0], [0.0, -0.4, 0.0], [0.0, 0.0, 0.0]])
    slip = np.array([[0.02, 0.001, 0.0], [0.02, 0.0, 0.0], [0.0, -0.5, 0.0], [0.0, 0.0, 0.0]])  # predicted at t_n
    history = np.array([[1e-5, 0.0, 0.0], [1e-5, 0.0, 0.0], [0.0, -2e-4, 0.0], [3e-5, -1e-5, 0.0]])
    force_last = np.array([[-0.1, 0.02, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.2, 0.0], [-0.6, 0.2, 0.0]])
    limits = np.array([10.0, 0.1, 0.5, 10.0])  # mu F_n [N]: far above, below the spring's force, below, far above
    coeff = np.column_stack([np.full(4, kt), np.full(4, ct), limits, np.full(4, dt), np.full(4, w)])
    f_out, h_out = wp.zeros(4, dtype=wp.vec3), wp.zeros(4, dtype=wp.vec3)
    wp.launch(evaluate_tangential, 4, inputs=[wp.array(history, dtype=wp.vec3),
                                               wp.array(np.stack([slip_half, slip, force_last], axis=1), dtype=wp.vec3),
                                               wp.array(coeff, dtype=float)], outputs=[f_out, h_out])
    f, h = f_out.numpy().astype(float), h_out.numpy().astype(float)

    def mean_slip(i, force):
        return slip[i] + 0.5 * w * dt * (force - force_last[i])

    # sticking: the force's own change over the kick enters the dashpot's velocity
    h0 = history[0] + slip_half[0] * dt
    np.testing.assert_allclose(h[0], h0, rtol=1e-6)
    np.testing.assert_allclose(f[0], -kt * h0 - ct * mean_slip(0, f[0]), rtol=1e-5)
    assert not np.allclose(f[0], -kt * h0 - ct * slip[0], rtol=1e-2)  # (the explicit dashpot differs)
    # at rest the spring carries its load: F = -k_t delta_t exactly
    np.testing.assert_allclose(f[3], -kt * history[3], rtol=1e-6)
    # sliding: |F_t| = mu F_n along the trial force, the spring holding it
    for i in (1, 2):
        spring = -kt * (history[i] + slip_half[i] * dt)
        trial = spring - ct * mean_slip(i, spring) / (1.0 + 0.5 * ct * w * dt)
        np.testing.assert_allclose(np.linalg.norm(f[i]), limits[i], rtol=1e-5)
        np.testing.assert_allclose(f[i], limits[i] * trial / np.linalg.norm(trial), rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(h[i], -(f[i] + ct * mean_slip(i, f[i])) / kt, rtol=1e-5, atol=1e-12)


def test_rolling_resistance_is_mu_r_times_the_normal_force_times_each_bodys_lever_arm():
    # EDEM type A: T_r = mu_r F_n R_i with R_i the distance from body i's centre of mass to the contact point
    arms = np.array([[[0.0, 0.0, 0.012], [0.0, 0.0, -0.008]],
                     [[0.003, 0.004, 0.0], [0.0, -0.02, 0.0]],  # a clump's end sphere: arm 5 mm off the centre line
                     [[0.0, 0.0, 0.01], [0.0, 0.0, -0.01]]])
    loads = np.array([[0.1, 2.0], [0.3, 0.7], [0.0, 5.0]])  # (mu_r, F_n [N]); mu_r = 0: no resistance
    out = wp.zeros((3, 3), dtype=float)
    wp.launch(evaluate_rolling, 3, inputs=[wp.zeros((1, 1), dtype=float), wp.array(arms, dtype=wp.vec3), wp.array(loads, dtype=float)], outputs=[out])
    got = out.numpy().astype(float)
    lever = np.linalg.norm(arms, axis=2)
    np.testing.assert_allclose(got[:, 1], loads[:, 0] * loads[:, 1] * lever[:, 0], rtol=1e-6)
    np.testing.assert_allclose(got[:, 2], loads[:, 0] * loads[:, 1] * lever[:, 1], rtol=1e-6)
    assert np.all(got[:, 0] == 0.0)  # the base rolling model applies no contact torque, only resistances

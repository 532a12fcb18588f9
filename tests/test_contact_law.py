"""The assembled contact law (Warp) against its float64 NumPy reference, and the sub-models' closed forms."""

import math

import numpy as np
import pytest
import warp as wp

from fjfsim.contact import (SLOTS, PairParameters, damping_ratio, hertz_mindlin, hertz_mindlin_reference,
                            hertz_normal_reference)


@wp.kernel
def evaluate_law(pairs: PairParameters, radius_eff: wp.array(dtype=float), mass_eff: wp.array(dtype=float),
                 overlap: wp.array(dtype=float), normal: wp.array(dtype=wp.vec3), velocity: wp.array(dtype=wp.vec3),
                 history: wp.array(dtype=wp.vec3), dt: float,
                 force_out: wp.array(dtype=wp.vec3), history_out: wp.array(dtype=wp.vec3), fn_out: wp.array(dtype=float)):
    i = wp.tid()
    f, h, fn, kn, state = hertz_mindlin(pairs, 0, radius_eff[i], mass_eff[i], overlap[i], normal[i], velocity[i], history[i],
                                        wp.vec4(0.0), 0.0, dt)
    force_out[i] = f
    history_out[i] = h
    fn_out[i] = fn


def test_warp_law_matches_numpy_reference_sticking_and_sliding():
    rng = np.random.default_rng(0)
    n = 400
    E, G, e, mu = 6.2e5, 1.0e5, 0.3, 0.4
    p = PairParameters()
    p.young_eff = wp.array([E], dtype=float)
    p.shear_eff = wp.array([G], dtype=float)
    p.damping_ratio = wp.array([damping_ratio(e)], dtype=float)
    p.static_friction = wp.array([mu], dtype=float)
    p.rolling_friction = wp.array([0.0], dtype=float)
    for slot in SLOTS:
        setattr(p, f"{slot}_parameters", wp.zeros(1, dtype=wp.vec4))
    p.n_materials = 1
    normal = rng.normal(size=(n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    args = dict(radius_eff=rng.uniform(0.004, 0.012, n), mass_eff=rng.uniform(0.002, 0.01, n),
                overlap=rng.uniform(1e-6, 5e-4, n), normal=normal, velocity=rng.normal(0, 0.05, (n, 3)),
                history=rng.normal(0, 3e-5, (n, 3)) * (rng.random((n, 1)) < 0.7))
    dt = 1e-4
    outs = [wp.zeros(n, dtype=wp.vec3), wp.zeros(n, dtype=wp.vec3), wp.zeros(n, dtype=float)]
    wp.launch(evaluate_law, n, inputs=[p, *(wp.array(args[k], dtype=wp.vec3 if args[k].ndim == 2 else float)
                                         for k in ("radius_eff", "mass_eff", "overlap", "normal", "velocity", "history")), dt],
              outputs=outs)
    force, hist, fn = (o.numpy() for o in outs)
    sliding = 0
    for i in range(n):
        f_ref, h_ref, fn_ref = hertz_mindlin_reference(E, G, damping_ratio(e), mu, args["radius_eff"][i], args["mass_eff"][i],
                                                       args["overlap"][i], normal[i], args["velocity"][i], args["history"][i], dt)
        scale = np.abs(f_ref).max() + 1e-6
        np.testing.assert_allclose(force[i], f_ref, atol=2e-5 * scale + 1e-7)
        np.testing.assert_allclose(hist[i], h_ref, atol=1e-5 * np.abs(h_ref).max() + 1e-10)
        assert fn[i] == pytest.approx(fn_ref, rel=1e-4, abs=1e-7)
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
def test_beta_from_restitution(e, beta):
    """beta = ln e / sqrt(ln^2 e + pi^2) (paper Eq. 7); damping_ratio is -beta."""
    assert -damping_ratio(e) == pytest.approx(beta, abs=1e-4)
    if e < 1:
        assert -damping_ratio(e) == pytest.approx(math.log(e) / math.sqrt(math.log(e) ** 2 + math.pi**2))

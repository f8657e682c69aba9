import math

import numpy as np

from ftc_core.discretize import expm, foh, zoh


def test_expm_rotation_closed_form():
    w, t = 3.0, 0.7
    a = np.array([[0.0, w], [-w, 0.0]]) * t
    expected = np.array([[math.cos(w * t), math.sin(w * t)], [-math.sin(w * t), math.cos(w * t)]])
    np.testing.assert_allclose(expm(a), expected, atol=1e-14)


def test_expm_large_norm_against_diagonalisation():
    rng = np.random.default_rng(1)
    v = rng.standard_normal((4, 4))
    d = np.array([-40.0, -3.0, 0.5, 2.0])
    a = v @ np.diag(d) @ np.linalg.inv(v)
    np.testing.assert_allclose(expm(a), v @ np.diag(np.exp(d)) @ np.linalg.inv(v), rtol=1e-10, atol=1e-10)


def test_expm_against_taylor_series():
    a = np.array([[0.1, -0.3, 0.2], [0.05, -0.2, 0.4], [0.3, 0.0, -0.1]])
    series, term = np.eye(3), np.eye(3)
    for k in range(1, 30):
        term = term @ a / k
        series = series + term
    np.testing.assert_allclose(expm(a), series, atol=1e-15)


def test_zoh_double_integrator_closed_form():
    dt = 0.002
    ad, bd = zoh([[0, 1], [0, 0]], [[0], [1]], dt)
    np.testing.assert_allclose(ad, [[1, dt], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(bd[:, 0], [dt * dt / 2, dt], atol=1e-15)


def test_foh_exact_for_ramp_input():
    # dx/dt = -a x + u with u(t) = t: x(t) = (a t - 1 + e^{-a t}) / a^2 from x(0) = 0
    a, dt = 5.0, 0.1
    ad, b0, b1 = foh([[-a]], [[1.0]], dt)
    x, exact = 0.0, lambda t: (a * t - 1 + math.exp(-a * t)) / a ** 2
    for k in range(20):
        x = ad[0, 0] * x + b0[0, 0] * (k * dt) + b1[0, 0] * ((k + 1) * dt)
    assert abs(x - exact(20 * dt)) < 1e-14
    # a ZOH discretisation of the same system is not exact for the ramp
    adz, bdz = zoh([[-a]], [[1.0]], dt)
    xz = 0.0
    for k in range(20):
        xz = adz[0, 0] * xz + bdz[0, 0] * (k * dt)
    assert abs(xz - exact(20 * dt)) > 1e-3

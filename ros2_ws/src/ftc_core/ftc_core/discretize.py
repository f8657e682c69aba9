"""Exact discretisation of continuous linear systems (numpy only).

``expm`` is the scaling-and-squaring Pade(6,6) matrix exponential (Golub & Van Loan, Matrix
Computations, Alg. 11.3.1): the argument is scaled by 2^-s so that its infinity norm is at most
1/2, where the diagonal Pade(6,6) approximant is accurate to about 1e-16 relative, and the result
is squared s times.

``zoh`` and ``foh`` discretise ``dx/dt = A x + B u`` over one sample time ``dt`` exactly, for an
input held constant over the sample (zero-order hold) or interpolated linearly between its values
at the two ends of the sample (first-order hold, non-causal triangle form):

    ZOH:  x_{k+1} = Ad x_k + Bd u_k
    FOH:  x_{k+1} = Ad x_k + B0 u_k + B1 u_{k+1}

Both use the matrix exponential of an augmented block matrix (Van Loan, IEEE TAC 1978), so no
inverse of A is needed and singular A (integrators) is fine.
"""

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.model_protocol import Matrix

_PADE6 = (1.0, 1 / 2, 5 / 44, 1 / 66, 1 / 792, 1 / 15840, 1 / 665280)


def expm(a: ArrayLike) -> Matrix:
    """Matrix exponential e^a of a square array (scaling and squaring, Pade(6,6))."""
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f'expm needs a square matrix, got shape {a.shape}')
    norm = np.linalg.norm(a, np.inf)
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    x = a / 2.0 ** s
    ident = np.eye(a.shape[0])
    power = ident
    num = _PADE6[0] * ident
    den = _PADE6[0] * ident
    for j, coef in enumerate(_PADE6[1:], start=1):
        power = power @ x
        num = num + coef * power
        den = den + (-1) ** j * coef * power
    e = np.linalg.solve(den, num)
    for _ in range(s):
        e = e @ e
    return e


def _check(a: ArrayLike, b: ArrayLike, dt: float) -> tuple[Matrix, Matrix]:
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float)
    b = b.reshape(a.shape[0], -1)
    if a.shape[0] != a.shape[1]:
        raise ValueError(f'A must be square, got shape {a.shape}')
    if not dt > 0:
        raise ValueError(f'sample time must be > 0, got {dt}')
    return a, b


def zoh(a: ArrayLike, b: ArrayLike, dt: float) -> tuple[Matrix, Matrix]:
    """Zero-order-hold discretisation: returns (Ad, Bd) = (e^{A dt}, int_0^dt e^{A s} ds B)."""
    a, b = _check(a, b, dt)
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = expm(big * dt)
    return e[:n, :n], e[:n, n:]


def foh(a: ArrayLike, b: ArrayLike, dt: float) -> tuple[Matrix, Matrix, Matrix]:
    """First-order-hold discretisation: returns (Ad, B0, B1) for u linear over [t_k, t_k+1].

    With the augmented system z = (x, u, du/dt), du/dt constant over the sample, the block
    exponential holds Ad, G1 = int_0^dt e^{A s} ds B and G2 = int_0^dt e^{A s}(dt - s) ds B;
    then B1 = G2 / dt and B0 = G1 - B1.
    """
    a, b = _check(a, b, dt)
    n, m = b.shape
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = a
    big[:n, n:n + m] = b
    big[n:n + m, n + m:] = np.eye(m)
    e = expm(big * dt)
    ad, g1, g2 = e[:n, :n], e[:n, n:n + m], e[:n, n + m:]
    b1 = g2 / dt
    return ad, g1 - b1, b1

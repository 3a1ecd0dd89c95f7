"""Radau IIA collocation on one interval: points, derivative and quadrature coefficients.

On ``tau in [0, 1]`` the state is the Lagrange polynomial through ``tau_0 = 0`` and the ``d``
Radau points ``tau_1 .. tau_d = 1``; ``C[r, j]`` is the derivative of basis polynomial ``r`` at
``tau_j`` (so ``sum_r C[r, j] x_r = h f(x_j)`` are the collocation equations on an interval of
length ``h``), and ``B[j]`` the quadrature weight of point ``j`` (``int_0^1 p = sum_j B[j] p(tau_j)``).
Radau IIA of degree ``d`` is of order ``2 d - 1`` and stiffly accurate (the last point is the
interval's end), which suits stiff drivetrain modes.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def radau(d=3):
    """``(tau, C, B)``: the points (with 0 first), derivative matrix ``(d+1, d+1)`` and the
    quadrature weights (``B[0] = 0``)."""
    tau = np.concatenate([[0.0], np.array(ca.collocation_points(d, "radau"))])
    n = d + 1
    C = np.zeros((n, n))
    B = np.zeros(n)
    for r in range(n):
        dp = np.polyder(_lagrange(tau, r))
        C[r] = [dp(tj) for tj in tau]
    for r in range(1, n):  # the quadrature of the d Radau points alone (order 2 d - 1)
        B[r] = np.polyint(_lagrange(tau[1:], r - 1))(1.0)
    return tau, C, B


def _lagrange(points, r):
    p = np.poly1d([1.0])
    for s, ts in enumerate(points):
        if s != r:
            p *= np.poly1d([1.0, -ts]) / (points[r] - ts)
    return p

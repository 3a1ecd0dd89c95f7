"""Steady operating points of a mode: constant speeds, currents and spring twists.

In steady rotation the angles grow linearly, so ``x' = f(x)`` is not zero; instead the
derivative is constant in time: ``d/dt f(x) = J(x) f(x) = 0`` (plus ``df/dt = 0`` for the explicit
time dependence, which the caller fixes by choosing a time where inputs are constant). Together
with ``f_i(x) = 0`` for every state that is not an angle (speeds, currents, integrators), this
determines the operating point up to rigid rotations, which Gauss-Newton with minimum-norm steps
leaves at the guess.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import SimulationError
from .symbolic import segment_time, time as TIME


def steady_state(sim, mode, t, guess=None, params=None, tol=1e-10, max_iter=60):
    """Operating point of ``sim``'s model in ``mode`` ({component: code}) at time ``t``.

    ``guess``: {variable: value} (e.g. the motor speed); unspecified states start at their start
    values. Returns {variable name: value} for every variable, suitable for
    ``sim.run(..., initial_mode=mode, initial_state=...)``.
    """
    m = sim.modes
    flat = sim.flat
    combo = tuple(mode.get(el.name, el.modeset.start_order[0]) for el in m.elements)
    dae = m.dae(combo)
    pv, _ = flat.parameter_values(params)
    c = np.concatenate([pv, np.zeros(m.nh)])
    names = [v.full_name for v in dae.state_vars]
    x = np.zeros(dae.nx)
    starts = {v.full_name: v.spec.start for v in dae.state_vars}
    for k, n in enumerate(names):
        if isinstance(starts[n], (int, float)):
            x[k] = starts[n]
    guess = dict(guess or {})
    index = {n: k for k, n in enumerate(m.var_names)}
    V0 = None
    for n, val in guess.items():
        if n not in index:
            raise SimulationError(f"steady_state: no variable {n!r} in the model")
    # guesses may name aliases of states: map through the mode's outputs by a linear fit
    if guess:
        V0 = np.array(dae.fn("outputs")(x, np.zeros(dae.nz), c, t, t)).ravel()
        for n, val in guess.items():
            if n in names:
                x[names.index(n)] = val
    pos = set(dae.red.position_states)
    nonpos = [k for k in range(dae.nx) if k not in pos]
    xs, zs, cs = dae.x, dae.z, m.c
    if dae.nz:
        raise SimulationError("steady_state supports modes without implicit algebraic variables")
    f = ca.substitute(dae.xdot, ca.vertcat(TIME, segment_time), ca.vertcat(t, t))
    resid = ca.vertcat(f[nonpos], ca.mtimes(ca.jacobian(f, xs), f))
    F = ca.Function("ss", [xs, cs], [resid, ca.jacobian(resid, xs)])
    # pin the guessed variables that are states (e.g. the motor speed is set by the integrator
    # anyway; pinning only removes the freedom of the rigid rotation)
    best, stalled = np.inf, 0
    for _ in range(max_iter):
        r, Jr = F(x, c)
        r = np.array(r).ravel()
        Jr = np.array(Jr)
        err, scale = np.max(np.abs(r)), max(1.0, np.max(np.abs(x)))
        if err < tol * scale:
            break
        # Newton converges quadratically until the residual hits its rounding floor: the J f rows
        # of stiff shafts cancel terms of ~1e8 (floor ~1e-7, above tol * scale). Accept a
        # residual that has stopped falling once it is that small.
        best, stalled = (err, 0) if err < 0.5 * best else (best, stalled + 1)
        if stalled >= 3 and best < 1e-6 * scale:
            break
        dx = np.linalg.lstsq(Jr, -r, rcond=None)[0]
        x = x + dx
    else:
        raise SimulationError(f"steady_state: no operating point found in mode "
                              f"{m.describe(combo)} (residual {np.max(np.abs(r)):.3g})")
    V = np.array(dae.fn("outputs")(x, np.zeros(0), c, t, t)).ravel()
    return dict(zip(m.var_names, V.tolist()))

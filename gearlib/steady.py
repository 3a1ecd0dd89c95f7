"""Steady operating points of a mode: constant speeds, currents and spring twists.

In steady rotation the angles grow linearly, so ``x' = f(x)`` is not zero; instead the
derivative is constant in time: ``d/dt f(x) = J(x) f(x) = 0`` (the caller picks a time at which
the inputs are constant), together with ``f_i(x) = 0`` for every state that is not an angle
(speeds, currents, integrators). This determines the operating point up to rigid rotations,
which Gauss-Newton with minimum-norm steps leaves at the guess. The derivative of the operating
point with respect to parameters follows from the implicit function theorem with the same
minimum-norm convention (:func:`steady_state_jacobian`), so sensitivities of a run that starts
from a steady state include how the start moves with the parameters.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import SimulationError
from .symbolic import segment_time, substitute, time as TIME


def _residual(sim, combo, t):
    """R(x, c) = [f_nonangle; J f] and its Jacobians in x and c, for mode ``combo`` at time t."""
    key = ("steady", combo, float(t))
    cache = sim.modes.__dict__.setdefault("_steady_fns", {})
    if key in cache:
        return cache[key]
    dae = sim.modes.dae(combo)
    if dae.nz:
        raise SimulationError("steady_state supports modes without implicit algebraic variables")
    pos = set(dae.red.position_states)
    nonpos = [k for k in range(dae.nx) if k not in pos]
    f = substitute(dae.xdot, ca.vertcat(TIME, segment_time), ca.vertcat(t, t))
    r = ca.vertcat(f[nonpos], ca.mtimes(ca.jacobian(f, dae.x), f))
    c = sim.modes.c
    F = ca.Function("steady", [dae.x, c], [ca.densify(r), ca.densify(ca.jacobian(r, dae.x)),
                                           ca.densify(ca.jacobian(r, c))])
    cache[key] = (dae, F)
    return dae, F


def _combo(sim, mode):
    return sim.modes.combo(mode, what="steady_state mode")


def steady_state(sim, mode, t, guess=None, params=None, tol=1e-10, max_iter=60):
    """Operating point of ``sim``'s model in ``mode`` ({component: code}) at time ``t``.

    ``guess``: {state variable: value} (e.g. the motor speed); other states start at their
    start values. Returns {variable name: value} for every variable, suitable for
    ``sim.run(..., initial_mode=mode, initial_state=...)``.
    """
    m = sim.modes
    combo = _combo(sim, mode)
    dae, F = _residual(sim, combo, t)
    pv, _ = sim.flat.parameter_values(params)
    c = np.concatenate([pv, np.zeros(m.nh)])
    names = [v.full_name for v in dae.state_vars]
    x = np.array([v.spec.start if isinstance(v.spec.start, (int, float)) else 0.0
                  for v in dae.state_vars], dtype=float)
    byname = {v.full_name: v for v in sim.flat.variables}
    for n, val in (guess or {}).items():
        var = byname.get(n)
        root, a, b = dae.red.alias_of.get(var, (None, 0, 0)) if var is not None else (None, 0, 0)
        if root is None or root.full_name not in names:
            raise SimulationError(f"steady_state: {n!r} is not a state (or an alias of one) in "
                                  f"mode {m.describe(combo)}; states: {', '.join(names)}")
        a = float(ca.evalf(substitute(a, m.c, c)))
        b = float(ca.evalf(substitute(b, m.c, c)))
        x[names.index(root.full_name)] = (val - b) / a
    x = _solve(F, x, c, tol, max_iter, lambda x, r, why: SimulationError(
        f"steady_state: no operating point found in mode {m.describe(combo)}: {why}; it stopped "
        f"at {_where(names, x)} with the residual {np.max(np.abs(r), initial=0.0):.3g} (largest "
        f"for {_worst(dae, r)}). Try a guess nearer the operating point (e.g. the expected "
        f"speeds), or check that one exists for these parameters"))
    V = np.array(dae.fn("outputs")(x, np.zeros(0), c, t, t)).ravel()
    return dict(zip(m.var_names, V.tolist(), strict=True))


def _solve(F, x, c, tol, max_iter, failure):
    """Gauss-Newton with minimum-norm steps and a backtracking line search on ``|R|``: a step
    is halved until the residual falls (by 1e-4 of the step's predicted decrease), so the
    iterates never run away from a guess where the residual is flat (a saturated tanh load).
    Converged at ``|R| < tol * max(1, |x|)``; also where no step makes the residual fall and it is
    below 1e-6 of that scale (the J f rows of stiff shafts cancel terms of ~1e8: their rounding
    floor is ~1e-7). Else ``failure(x, r, why)`` is raised."""
    r = np.array(F(x, c)[0]).ravel()
    for _ in range(max_iter):
        err, scale = np.max(np.abs(r), initial=0.0), max(1.0, np.max(np.abs(x), initial=0.0))
        if err < tol * scale:
            return x
        Jr = np.array(F(x, c)[1])
        dx = np.linalg.lstsq(Jr, -r, rcond=None)[0]
        norm, alpha = np.linalg.norm(r), 1.0
        while alpha >= 1e-12:
            r_new = np.array(F(x + alpha * dx, c)[0]).ravel()
            if np.all(np.isfinite(r_new)) and np.linalg.norm(r_new) <= (1.0 - 1e-4 * alpha) * norm:
                break
            alpha *= 0.5
        else:
            if err < 1e-6 * scale:
                return x  # the residual's rounding floor
            raise failure(x, r, "no step along the Newton direction lowers the residual")
        x, r = x + alpha * dx, r_new
    if np.max(np.abs(r), initial=0.0) < 1e-6 * max(1.0, np.max(np.abs(x), initial=0.0)):
        return x
    raise failure(x, r, f"{max_iter} iterations did not converge")


def _where(names, x, most=4):
    return ", ".join(f"{n} = {v:.6g}" for n, v in list(zip(names, x, strict=True))[:most]) or "(no states)"


def _worst(dae, r):
    """The residual row that is largest: a state's derivative or its rate of change."""
    pos = set(dae.red.position_states)
    nonpos = [k for k in range(dae.nx) if k not in pos]
    labels = [f"d{dae.state_names[k]}/dt" for k in nonpos] + \
        [f"d^2 {n}/dt^2" for n in dae.state_names]
    return labels[int(np.argmax(np.abs(r)))] if len(r) else "-"


def steady_state_jacobian(sim, mode, t, values, params=None, wrt=()):
    """Derivative of the operating point's states (mode order) with respect to the free
    parameters ``wrt``: ``dx/dp = -pinv(R_x) R_p`` (minimum-norm, like the solve)."""
    m = sim.modes
    combo = _combo(sim, mode)
    dae, F = _residual(sim, combo, t)
    pv, _ = sim.flat.parameter_values(params)
    c = np.concatenate([pv, np.zeros(m.nh)])
    x = np.array([values[v.full_name] for v in dae.state_vars], dtype=float)
    _, Jx, Jc = (np.array(v) for v in F(x, c))
    idx = [sim.flat.param_index[w] for w in wrt]
    return -np.linalg.pinv(Jx) @ Jc[:, idx]

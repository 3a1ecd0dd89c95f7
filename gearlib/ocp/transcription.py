"""One phase of a multi-phase problem, transcribed by Radau collocation, and the junction
between two phases.

A phase is a mode combination's reduced DAE ``x' = f(x, z, c, t, ts)``, ``0 = a(x, z, c, t,
ts)`` over ``[t0, t0 + T]`` (``T`` a decision), cut into ``N`` equal intervals. On interval ``i``
the state is a polynomial through its start and the Radau points; at each point the
collocation equations, the algebraic equations and the mode's invariants (``g >= 0``) hold. The
controls (parameters of ``c``) are linear on each interval between their mesh values; ``ts`` is
the interval's midpoint (piecewise-in-time inputs choose their piece with it).

At a junction the element that switches has its invariant, in the mode before, at zero; the
next mode's states take the values their variables have at the end of the phase before, and the
held values of the elements whose mode changes are captured there.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass
class PhaseVars:
    """The decisions of one phase and what the next phase starts from."""
    T: ca.MX
    t0: ca.MX
    X: list = field(default_factory=list)  # per interval: (nx, d) states at the Radau points
    Z: list = field(default_factory=list)  # per interval: (nz, d)
    U: ca.MX = None  # (nu, N + 1) control values at the mesh points
    x_end: ca.MX = None
    z_end: ca.MX = None
    c_end: ca.MX = None
    cost: ca.MX = 0
    times: list = field(default_factory=list)  # MX times of the collocation points


def constants(c_base, ctrl_idx, u):
    """``c`` with the control entries ``ctrl_idx`` set to ``u``."""
    if not ctrl_idx:
        return c_base
    parts = ca.vertsplit(c_base)
    for k, i in enumerate(ctrl_idx):
        parts[i] = u[k]
    return ca.vertcat(*parts)


def graded_mesh(N, first=1e-5):
    """``N + 1`` mesh fractions of a phase from 0 to 1, the intervals growing geometrically from
    ``first`` at both ends towards the middle: boundary layers at a phase's ends (a breakaway,
    a lock through a steep Stribeck curve) are resolved without a fine mesh throughout."""
    half = N // 2
    if half < 2 or first * N >= 1.0:
        return np.linspace(0.0, 1.0, N + 1)
    lo, hi = 1.0, 1e3
    for _ in range(200):  # the growth q with first * (q^half - 1) / (q - 1) = 1/2 (less the odd one)
        q = 0.5 * (lo + hi)
        total = first * (q ** half - 1.0) / (q - 1.0)
        lo, hi = (q, hi) if total < 0.5 * (1.0 - (N % 2) * first * q ** half) else (lo, q)
    w = first * q ** np.arange(half)
    widths = np.concatenate([w, [1.0 - 2.0 * w.sum()] if N % 2 else [], w[::-1]])
    return np.concatenate([[0.0], np.cumsum(widths / widths.sum())])


def transcribe_phase(opti, dae, fns, N, colloc, t0, x0, c_base, ctrl_idx, u_bounds, guess,
                     integrand=None, path=(), mesh=None, ending=None):
    """Add phase ``dae``'s variables and constraints to ``opti``; returns :class:`PhaseVars`.

    ``fns``: the mode's ``ode`` and ``inv`` Functions; ``x0``: the start state (MX);
    ``c_base``: its constants; ``ctrl_idx``/``u_bounds``: the controls and their (lower, upper)
    bounds; ``guess(t) -> (x, z, u)`` numbers for the initial point; ``integrand``: a Function
    of (x, z, c, t, ts) whose integral adds to the cost; ``path``: (Function, lower, upper)
    bounds on expressions at every point; ``mesh``: the ``N + 1`` mesh fractions of the phase
    (default: equal intervals); ``ending``: the index of the invariant whose zero ends the
    phase, left out at the last point (the junction holds it at zero there: the same constraint
    twice, as an equality and an inequality, has no unique multipliers)."""
    tau, C, B = colloc
    mesh = np.linspace(0.0, 1.0, N + 1) if mesh is None else np.asarray(mesh, float)
    d = len(tau) - 1
    nx, nz, nu = dae.nx, dae.nz, len(ctrl_idx)
    ph = PhaseVars(T=opti.variable(), t0=t0)
    T0 = guess.duration
    opti.set_initial(ph.T, T0)
    opti.subject_to(ph.T >= 1e-6 * max(T0, 1e-3))
    ph.U = opti.variable(nu, N + 1) if nu else ca.MX(0, N + 1)
    ph.mesh = mesh
    for k in range(N + 1):
        _, _, ug = guess(guess.t0 + T0 * mesh[k])
        if nu:
            opti.set_initial(ph.U[:, k], ug)
    if nu:
        lo, hi = u_bounds
        for k in range(N + 1):
            opti.subject_to(opti.bounded(lo, ph.U[:, k], hi))
    x_start = x0
    for i in range(N):
        Xc = opti.variable(nx, d)
        Zc = opti.variable(nz, d) if nz else ca.MX(0, d)
        ph.X.append(Xc)
        ph.Z.append(Zc)
        h = ph.T * (mesh[i + 1] - mesh[i])
        start = t0 + ph.T * mesh[i]
        ts = start + 0.5 * h
        pts = [x_start] + [Xc[:, j] for j in range(d)]
        for j in range(1, d + 1):
            tg = guess.t0 + T0 * (mesh[i] + (mesh[i + 1] - mesh[i]) * tau[j])
            xg, zg, _ = guess(tg)
            opti.set_initial(Xc[:, j - 1], xg)
            if nz:
                opti.set_initial(Zc[:, j - 1], zg)
            tj = start + tau[j] * h
            u = ph.U[:, i] + (ph.U[:, i + 1] - ph.U[:, i]) * tau[j] if nu else ca.MX(0, 1)
            args = (pts[j], Zc[:, j - 1], constants(c_base, ctrl_idx, u), tj, ts)
            deriv = sum(C[r, j] * pts[r] for r in range(d + 1))
            last = i == N - 1 and j == d
            _point(opti, dae, fns, args, deriv, h, path, ending if last else None)
            if integrand is not None:
                ph.cost = ph.cost + h * B[j] * integrand(*args)
            ph.times.append(tj)
        x_start = Xc[:, d - 1]
    ph.x_end = x_start
    ph.z_end = ph.Z[-1][:, d - 1] if nz else ca.MX(0, 1)
    u_end = ph.U[:, N] if nu else ca.MX(0, 1)
    ph.c_end = constants(c_base, ctrl_idx, u_end)
    ph.ts_end = t0 + ph.T * 0.5 * (mesh[N - 1] + mesh[N])
    return ph


def _point(opti, dae, fns, args, deriv, h, path, skip=None):
    """At one collocation point (``args`` = x, z, c, t, ts): the collocation equation (``deriv``
    the state polynomial's derivative, times the interval ``h``), the algebraic equations, the
    mode's invariants but ``skip`` and the path bounds."""
    xdot, alg = fns["ode"](*args)
    opti.subject_to(deriv == h * xdot)
    if dae.nz:
        opti.subject_to(alg == 0)
    keep = [k for k in range(dae.inv.numel()) if k != skip]
    if keep:
        g = fns["inv"](*args)[0]
        opti.subject_to(g[keep] / ca.DM(np.asarray(dae.inv_nominal, float)[keep]) >= 0)
    for f, lo, hi in path:
        opti.subject_to(opti.bounded(lo, f(*args), hi))


def junction(manager, dae_a, dae_b, ph, event_invariant, changed):
    """The next phase's start state and constants after phase ``ph`` in ``dae_a``; the
    constraint list that makes the switch happen there (``dae_a``'s invariant
    ``event_invariant`` at zero). ``changed``: the mode elements whose code changes."""
    t_end = ph.t0 + ph.T
    V = dae_a.fn("outputs")(ph.x_end, ph.z_end, ph.c_end, t_end, ph.ts_end)
    idx = manager.index_of_states(dae_b)
    x_b = ca.vertcat(*[V[int(k)] for k in idx]) if len(idx) else ca.MX(0, 1)
    c_b = ph.c_end
    if manager.nh and changed:
        p = c_b[:manager.np]
        new = manager.hold_fn(V, p)
        parts = ca.vertsplit(c_b)
        for k in changed:
            sl = manager.hold_slices[k]
            for j in range(sl.start, sl.stop):
                parts[j] = new[j - manager.np]
        c_b = ca.vertcat(*parts)
    cons = []
    if event_invariant is not None:
        g = dae_a.fn("inv")(ph.x_end, ph.z_end, ph.c_end, t_end, ph.ts_end)[0]
        cons.append(g[event_invariant] / float(dae_a.inv_nominal[event_invariant]) == 0)
    return x_b, c_b, cons


def mesh_guess(res, dae, controls, t0, t1):
    """``guess(t) -> (x, z, u)`` from the recorded results ``res`` (states and unknowns of
    ``dae`` by their variables' names) and ``controls(t)``."""
    names = dae.state_names
    znames = list(dae.z_names)

    def g(t):
        tt = min(max(t, t0), t1)
        x = np.array([res.at(n, tt) for n in names])
        z = np.array([res.at(n, tt) if n in res else 0.0 for n in znames])
        return x, z, controls(tt)
    g.t0, g.duration = t0, t1 - t0
    return g

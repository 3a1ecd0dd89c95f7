"""The segment integrators: IDAS over one span of one mode, from the mode's DAE as a Function.

One layout serves simulation and sensitivities. A call integrates ``tau in [0, 1]`` with
``t = t0 + H tau``. The DAE Function ``dae(tau, X, Z, P) -> (ode, alg)`` holds everything about
the mode: ``X = [y; q; tau]`` with ``y = T x`` the mode's states (``T`` a constant change of
coordinates, the identity unless given), ``q`` quadratures (the energy integrals, a
functional's integrands) and a clock, so that a mode without states still integrates; ``Z``
its implicit algebraic unknowns; ``P = [c; t0; H; ts]``, the constants (parameters and held
values), the span and the segment time. The same integrator can be built again from the
Function in another process (:mod:`gearlib.jitcache`) and gives the same results to the bit.

Three variants are built from it: :func:`build` (the state, ``grid`` samples per call),
:func:`build_tangent` (the state and ``n`` tangent columns, one solve: the tangents belong to
the trajectory returned) and :func:`build_with_constant_states` (chosen constants carried as
states, for the reverse derivative of the flow).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .symbolic import substitute


def dae_function(dae, nc, rates=None, T=None):
    """``dae(tau, X, Z, P) -> (ode, alg)`` of a mode (a :class:`gearlib.modes.ModeDAE`) scaled
    to ``tau``: ``ode = H [T x'; rates(x, z, c, t, ts)] ++ [1]`` with ``x = T^-1 y``.

    ``rates``: callable ``(x, z, c, t, ts) -> SX column`` of the quadratures' rates (None:
    none); ``T``: an invertible ``(nx, nx)`` array (None: the identity)."""
    nx, nz = dae.nx, dae.nz
    nq = 0 if rates is None else _rates_size(dae, nc, rates)
    X = ca.SX.sym("X", nx + nq + 1)
    Z = ca.SX.sym("Z", nz)
    P = ca.SX.sym("P", nc + 3)
    tau = ca.SX.sym("tau")
    c, t0, H, ts = P[:nc], P[nc], P[nc + 1], P[nc + 2]
    t = t0 + H * tau
    x = X[:nx] if T is None else ca.mtimes(ca.DM(np.linalg.inv(T)), X[:nx])
    xdot, alg = dae.fn("ode")(x, Z, c, t, ts)
    if T is not None:
        xdot = ca.mtimes(ca.DM(T), xdot)
    rhs = [H * xdot]
    if nq:
        rhs.append(H * rates(x, Z, c, t, ts))
    rhs.append(ca.SX(1, 1))
    return ca.Function("dae", [tau, X, Z, P], [ca.densify(ca.vertcat(*rhs)), ca.densify(alg)],
                       ["tau", "X", "Z", "P"], ["ode", "alg"])


def _rates_size(dae, nc, rates):
    x, z = ca.SX.sym("x", dae.nx), ca.SX.sym("z", dae.nz)
    return rates(x, z, ca.SX.sym("c", nc), ca.SX.sym("t"), ca.SX.sym("ts")).numel()


def _symbols(dae_fn):
    syms = [ca.SX.sym(n, *dae_fn.size_in(i)) for i, n in enumerate(("tau", "X", "Z", "P"))]
    return (*syms, *dae_fn(*syms))


def build(name, dae_fn, grid, opts):
    """IDAS integrator of ``dae_fn`` with ``grid`` output samples over ``tau in [0, 1]``;
    ``x = X``, ``p = P``."""
    tau, X, Z, P, ode, alg = _symbols(dae_fn)
    d = {"x": X, "p": P, "t": tau, "ode": ode}
    if Z.numel():
        d["z"] = Z
        d["alg"] = alg
    return ca.integrator(name, "idas", d, 0.0, list(np.linspace(0.0, 1.0, grid + 1)[1:]), opts)


def build_tangent(name, dae_fn, n, opts):
    """IDAS integrator of the state and ``n`` tangent columns over ``tau in [0, 1]``:
    ``dS/dtau = ode_X S + ode_P Sp``; ``x = [X; vec(S)]``, ``p = [P; vec(Sp)]`` (column-major).
    Modes with implicit algebraic unknowns are not supported (a ModeDAE of the sensitivities
    has none)."""
    tau, X, Z, P, ode, _ = _symbols(dae_fn)
    if Z.numel():
        raise ValueError("tangent integrators need modes without implicit algebraic unknowns")
    Sx = ca.SX.sym("Sx", X.numel(), n)
    Sp = ca.SX.sym("Sp", P.numel(), n)
    dode = ca.mtimes(ca.jacobian(ode, X), Sx) + ca.mtimes(ca.jacobian(ode, P), Sp)
    return ca.integrator(name, "idas", {
        "x": ca.vertcat(X, ca.vec(Sx)), "p": ca.vertcat(P, ca.vec(Sp)), "t": tau,
        "ode": ca.densify(ca.vertcat(ode, ca.vec(dode)))}, 0.0, [1.0], opts)


def build_with_constant_states(name, dae_fn, idx, opts):
    """IDAS integrator over ``tau in [0, 1]`` with the entries ``idx`` of ``P`` carried as
    constant states: ``x = [X; P[idx]]``, ``p = P`` (whose entries ``idx`` are then unused).
    Its reverse derivative integrates the cotangents of those constants together with the
    state's, under IDAS's error control."""
    tau, X, Z, P, ode, _ = _symbols(dae_fn)
    if Z.numel():
        raise ValueError("these integrators need modes without implicit algebraic unknowns")
    Pc = ca.SX.sym("Pc", len(idx))
    Pfull = ca.vertcat(*[Pc[idx.index(k)] if k in idx else P[k] for k in range(P.numel())])
    ode_c = ca.vertcat(substitute(ode, P, Pfull), ca.SX.zeros(len(idx)))
    return ca.integrator(name, "idas", {"x": ca.vertcat(X, Pc), "p": P, "t": tau,
                                        "ode": ca.densify(ode_c)}, 0.0, [1.0], opts)

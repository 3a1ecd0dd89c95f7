"""The segment integrator: IDAS over one span of one mode, from the mode's DAE as a Function.

A call integrates ``tau in [0, 1]`` with ``t = t0 + H tau`` and returns ``grid`` samples at
``tau = k / grid``. The DAE Function ``dae(tau, X, Z, P) -> (ode, alg)`` holds everything about
the mode (``X``: its states, the energy integrals and one constant state so that a mode without
states still integrates; ``Z``: implicit algebraic unknowns; ``P = [c; t0; H; ts]``), so that
the same integrator can be built again from it in another process (:mod:`gearlib.jitcache`)
and gives the same results to the bit.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def dae_function(dae, n_energy, nc):
    """``dae(tau, X, Z, P) -> (ode, alg)`` of a mode (a :class:`gearlib.modes.ModeDAE`) scaled
    to ``tau``: ``ode = H [x'; supplied and dissipated power; 0]``."""
    nx, nz = dae.nx, dae.nz
    X = ca.SX.sym("X", nx + n_energy + 1)
    Z = ca.SX.sym("Z", nz)
    P = ca.SX.sym("P", nc + 3)
    tau = ca.SX.sym("tau")
    c, t0, H, ts = P[:nc], P[nc], P[nc + 1], P[nc + 2]
    t = t0 + H * tau
    x = X[:nx]
    xdot, alg = dae.fn("ode")(x, Z, c, t, ts)
    rhs = [H * xdot]
    if n_energy:
        e = dae.fn("energy")(x, Z, c, t, ts)
        rhs.append(H * e[1:3])
    rhs.append(ca.SX(1, 1))
    return ca.Function("dae", [tau, X, Z, P], [ca.densify(ca.vertcat(*rhs)), ca.densify(alg)],
                       ["tau", "X", "Z", "P"], ["ode", "alg"])


def build(name, dae_fn, grid, opts):
    """IDAS integrator of ``dae_fn`` with ``grid`` output samples over ``tau in [0, 1]``."""
    tau, X, Z, P = (ca.SX.sym(n, *dae_fn.size_in(i)) for i, n in enumerate(("tau", "X", "Z", "P")))
    ode, alg = dae_fn(tau, X, Z, P)
    d = {"x": X, "p": P, "t": tau, "ode": ode}
    if Z.numel():
        d["z"] = Z
        d["alg"] = alg
    return ca.integrator(name, "idas", d, 0.0, list(np.linspace(0.0, 1.0, grid + 1)[1:]), opts)

"""The CasADi functions of one mode that the chain rule needs: its segment integrators (plain,
with tangents, with constants as states for the reverse derivative; :mod:`gearlib.idas`), its
invariants, right-hand side, transition and signals with their Jacobians.

The integrators take ``y = T x`` as their states (:func:`slip_coordinates`): slip speeds of
the mode's slipping elements become coordinates, so that the error test holds each slip speed
to its own tolerance rather than a difference of two large speeds to theirs.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .. import idas
from ..errors import GearlibError
from ..symbolic import segment_time, time as TIME

#: the sensitivity integrators take slip speeds with numeric coefficients as coordinates
#: (slip_coordinates); False keeps the mode's own states
SLIP_COORDINATES = True


def slip_coordinates(dae):
    """A constant change of coordinates ``y = T x`` for the sensitivity integrators of a mode
    (None: keep ``x``), which makes slip speeds of its slipping elements coordinates.

    Each invariant that is linear in ``x`` with numeric coefficients (``w_rel >= 0`` of a
    slipping clutch between two flanges whose speeds are states) replaces one state of its
    support. The error test then holds that slip speed to ``atol + rtol |w_rel|``, not to
    ``rtol`` times the speeds it is the difference of. Slip speeds with parameters in their
    coefficients (behind a gear, ``w_b - w_a / ratio``) stay differences of states: as
    coordinates they would be fixed at the model's parameter values (docs/optimisation.md)."""
    T = np.eye(dae.nx)
    taken = set()  # states already replaced
    for k in range(dae.inv.numel()):
        J = ca.densify(ca.jacobian(dae.inv[k], dae.x))
        if ca.symvar(J):
            continue
        row = np.array(ca.evalf(J)).ravel()
        free = [j for j in np.flatnonzero(row) if j not in taken]
        if not free:
            continue
        piv = max(free, key=lambda j: abs(row[j]))
        trial = T.copy()
        trial[piv] = row
        if np.linalg.cond(trial) < 1e6:  # independent of the rows already taken
            T = trial
            taken.add(piv)
    return T if taken else None


class ModeMaps:
    """CasADi functions of one mode needed by the chain rule (built on first use)."""

    def __init__(self, sim, dae, signals, integrands):
        self.sim = sim
        self.dae = dae
        m = sim.modes
        self.nx, self.nc = dae.nx, m.c.numel()
        if dae.nz:
            raise GearlibError(f"sensitivities need modes without implicit algebraic variables; "
                               f"mode {m.describe(dae.combo)} has {dae.nz}")
        x, c = dae.x, m.c
        t, ts = TIME, segment_time
        self.nq = len(integrands)
        qexpr = [dae.to_mode(signals(e)) for e in integrands]
        qf = ca.Function("q", [x, c, t, ts], [ca.densify(ca.vertcat(*qexpr)) if qexpr else ca.SX(0, 1)])
        # the integrators' states are y = T x (see slip_coordinates)
        self.T = slip_coordinates(dae) if SLIP_COORDINATES else None
        if self.T is not None:
            self.Ti = np.linalg.inv(self.T)
        self.dae_fn = idas.dae_function(dae, self.nc, lambda x_, z_, c_, t_, ts_: qf(x_, c_, t_, ts_),
                                        self.T)
        rtol = sim.rtol
        opts = {"reltol": rtol, "abstol": rtol * sim.atol / sim.rtol, "max_num_steps": 10 * sim.max_steps,
                "calc_ic": True, "disable_internal_warnings": True,
                "fsens_err_con": True}  # forward sensitivities under the same error control
        opts.update(sim.solver_options)
        from ..simulate import quiet_stderr
        with quiet_stderr():
            self.F = idas.build("seg", self.dae_fn, 1, opts)
            # for the pieces next to a fast unstable transient (a Stribeck breakaway or
            # lock-up): at most ~1/1000 of the piece per step (see pieces.split), since
            # BDF underestimates the growth of unstable modes with long steps
            self._opts_fine = dict(opts, max_step_size=1.0 / 1000)
            self.Ff = idas.build("seg_fine", self.dae_fn, 1, self._opts_fine)
        self._opts = opts
        self._tan = {}
        self._rev = {}
        # invariants with gradients
        g = dae.inv
        self.inv = ca.Function("invj", [x, c, t, ts],
                               [ca.densify(g), ca.densify(ca.jacobian(g, x)), ca.densify(ca.jacobian(g, c)),
                                ca.densify(ca.jacobian(g, t))]) if g.numel() else None
        self.f = ca.Function("f", [x, c, t, ts], [ca.densify(dae.xdot), ca.densify(qf(x, c, t, ts))])
        # time derivatives of f and of the integrands along the mode's solution
        xd, qv = dae.xdot, qf(x, c, t, ts)
        self.fdot = ca.Function("fdot", [x, c, t, ts], [ca.densify(ca.vertcat(
            ca.mtimes(ca.jacobian(xd, x), xd) + ca.jacobian(xd, t),
            ca.mtimes(ca.jacobian(qv, x), xd) + ca.jacobian(qv, t)))])
        self.fx = ca.Function("fx", [x, c, t, ts], [ca.densify(ca.jacobian(dae.xdot, x))])
        V = dae.V
        self.V = ca.Function("V", [x, c, t, ts],
                             [ca.densify(V), ca.densify(ca.jacobian(V, x)),
                              ca.densify(ca.jacobian(V, c)), ca.densify(ca.jacobian(V, t))])
        self._sig = {}
        self.signals = signals

    def signal(self, name):
        """y, dy/dx, dy/dc, dy/dt and the time derivative along the mode's solution."""
        f = self._sig.get(name)
        if f is None:
            dae, m = self.dae, self.sim.modes
            y = dae.to_mode(self.signals(name))
            ydot = dae.time_derivative(y)
            yddot = dae.time_derivative(ydot)
            f = ca.Function("y", [dae.x, m.c, TIME, segment_time],
                            [ca.densify(y), ca.densify(ca.jacobian(y, dae.x)),
                             ca.densify(ca.jacobian(y, m.c)), ca.densify(ca.jacobian(y, TIME)),
                             ca.densify(ydot), ca.densify(yddot)])
            self._sig[name] = f
        return f

    def flow(self, c, ts, fine, x0, q0, t0, H, idx=None):
        """State [x; q] at t0 + H starting from (x0, q0) at t0, with constants ``c`` and segment
        time ``ts`` (``fine``: with the short steps of a piece next to a fast unstable
        transient); with ``idx``, by the integrator that :meth:`reverse` differentiates for
        those constants (its own steps, so that the adjoint follows the trajectory the sweep
        located the events on)."""
        X0 = np.concatenate([x0, q0, [0.0]])
        P = np.concatenate([c, [t0, H, ts]])
        Y0 = self._to_y(X0)
        if idx is None:
            yf = np.array((self.Ff if fine else self.F)(x0=Y0, p=P)["xf"]).ravel()
        else:
            Fa, _ = self._adjoint(tuple(idx), fine)
            Pi = P[list(idx)]
            yf = np.array(Fa(x0=np.concatenate([Y0, Pi]), p=P)["xf"]).ravel()[:len(X0)]
        xf = self._to_x(yf)
        return xf, X0, P, {"xf": xf, "fine": fine}

    def _to_y(self, X):
        """The integrators' coordinates ``y = T x`` of the state rows of ``X`` (a vector or
        columns; the rows after the state are kept)."""
        return X if self.T is None else self._rows(self.T, X)

    def _to_x(self, Y):
        return Y if self.T is None else self._rows(self.Ti, Y)

    def _rows(self, M, X):
        out = np.array(X, float, copy=True)
        out[:self.nx] = M @ out[:self.nx]
        return out

    def tangent_flow(self, fine, X0, P, dX0, dP, pbar=None, max_steps=None, tol_factor=1.0):
        """End state and tangents ``(X(1), dX(1))`` of one solve of the state together with its
        sensitivity equations ``dS/dtau = ode_X S + ode_P dP``: the tangents belong to exactly
        the trajectory returned, so that an event can be located on it (see
        :func:`gearlib.sensitivity.locate.to_event`).

        ``pbar``: magnitudes of the parameters of the columns. Column ``j`` is integrated as
        ``pbar[j] S[:, j]`` (the equations are linear in S), so that the error test holds
        ``S[:, j]`` to the absolute tolerance ``atol / pbar[j]``, as IDAS's own
        ``IDASensEEtolerances`` does. Held to ``atol`` itself, the tangents w.r.t. a small
        inertia through a long steady phase (where they are round-off) made IDAS resolve the
        shaft oscillations of that round-off, and run out of steps.

        ``tol_factor`` scales both tolerances (the step checks' re-integrations,
        :func:`gearlib.sensitivity.checks.consensus`)."""
        n = dX0.shape[1]
        key = (n, fine, max_steps, tol_factor)
        F = self._tan.get(key)
        if F is None:
            from ..simulate import quiet_stderr
            with quiet_stderr():
                F = idas.build_tangent("seg_tan", self.dae_fn, n, dict(
                    self._opts_fine if fine else self._opts,
                    **({"max_num_steps": max_steps} if max_steps else {}),
                    reltol=self._opts["reltol"] * tol_factor,
                    abstol=self._opts["abstol"] * tol_factor))
            self._tan[key] = F
        sc = np.ones(n) if pbar is None else np.asarray(pbar, float)
        nX = len(X0)
        r = F(x0=np.concatenate([self._to_y(X0), (self._to_y(dX0) * sc).ravel(order="F")]),
              p=np.concatenate([P, (np.asarray(dP, float) * sc).ravel(order="F")]))
        xf = np.array(r["xf"]).ravel()
        return self._to_x(xf[:nX]), self._to_x(xf[nX:].reshape((nX, n), order="F") / sc)

    def growth_rate(self, x, c, t, ts):
        """Largest real part of the eigenvalues of df/dx (> 0: an unstable transient)."""
        J = np.array(self.fx(x, c, t, ts))
        if not J.size or not np.all(np.isfinite(J)):
            return 0.0
        return float(np.max(np.linalg.eigvals(J).real))

    def _adjoint(self, idx, fine):
        """The segment integrator with the constants ``idx`` as constant states, and its
        reverse derivative (cached)."""
        Fr = self._rev.get((idx, fine))
        if Fr is None:
            from ..simulate import quiet_stderr
            with quiet_stderr():
                Fa = idas.build_with_constant_states("seg_adj", self.dae_fn, list(idx),
                                                     self._opts_fine if fine else self._opts)
            Fr = (Fa, Fa.reverse(1))
            self._rev[(idx, fine)] = Fr
        return Fr

    def reverse(self, X0, P, out, adj_xf, idx):
        """Adjoint of the flow: (d x0, d p) for the cotangent ``adj_xf`` of the end state; only
        the entries ``idx`` of p are computed (the others are returned as zero).

        The constants in ``idx`` are carried as constant states of the adjoint integrator: IDAS
        then integrates their adjoints with the adjoint state, under error control (its
        backward quadratures for adj_p are not)."""
        idx = tuple(idx)
        fine = bool(out["fine"])
        Fa, R = self._adjoint(idx, fine)
        Pi = np.asarray(P)[list(idx)]
        Xa0 = np.concatenate([self._to_y(X0), Pi])
        xf = np.concatenate([self._to_y(np.array(out["xf"]).ravel()), Pi])
        # cotangents transform with the inverse transpose
        adj_y = adj_xf if self.T is None else self._rows(self.Ti.T, adj_xf)
        r = R(x0=Xa0, p=P, out_xf=xf, adj2_xf=np.concatenate([adj_y, np.zeros(len(idx))]))
        a = np.array(r["adj2_x0"]).ravel()
        pb = np.zeros(len(P))
        pb[list(idx)] = a[len(X0):]
        ax = a[:len(X0)]
        return (ax if self.T is None else self._rows(self.T.T, ax)), pb

"""Gradient-based optimisation of simulation outputs with IPOPT (CasADi ``nlpsol``).

The objective and constraints are functionals of a hybrid simulation; their exact gradients
come from :mod:`gearlib.sensitivity` (through every mode switch). IPOPT sees them through CasADi
callbacks, with a limited-memory Hessian approximation. Evaluations are cached by the decision
vector, since IPOPT asks for values and gradients at the same point.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import GearlibError


@dataclass
class OptimisationResult:
    x: np.ndarray
    f: float
    g: np.ndarray
    f0: float
    g0: np.ndarray
    iterations: int
    status: str
    success: bool
    evaluations: int
    wall_s: float
    history: list = field(default_factory=list)  # (evaluation, f, max constraint violation)
    returned: str = "ipopt"  # "ipopt": IPOPT's last iterate; "best": the best evaluated point


class _Problem:
    """Caches values (line-search points need only these) and gradients by decision vector."""

    def __init__(self, evaluate, n, m, lbg, ubg, log):
        self.evaluate = evaluate
        self.n, self.m = n, m
        self.lbg, self.ubg = np.asarray(lbg, float), np.asarray(ubg, float)
        self._vals = {}
        self._grads = {}
        self.count = 0
        self.gradients = 0
        self.log = log
        self.history = []
        self._x = {}

    def values(self, x):
        x = np.asarray(x, float).ravel()
        key = x.tobytes()
        if key not in self._vals:
            if key in self._grads:
                f, g, _, _ = self._grads[key]
            else:
                f, g = self.evaluate(x, False)[:2]
            self._remember(key, float(f), np.asarray(g, float).ravel())
        return self._vals[key]

    def grads(self, x):
        x = np.asarray(x, float).ravel()
        key = x.tobytes()
        if key not in self._grads:
            f, g, df, dg = self.evaluate(x, True)
            self.gradients += 1
            g = np.asarray(g, float).ravel()
            self._grads[key] = (float(f), g, np.asarray(df, float).ravel(),
                                np.asarray(dg, float).reshape(self.m, self.n))
            if key not in self._vals:
                self._remember(key, float(f), g)
        return self._grads[key]

    def _remember(self, key, f, g):
        self._vals[key] = (f, g)
        self.count += 1
        viol = float(np.max(np.concatenate([[0.0], self.lbg - g, g - self.ubg])))
        self.history.append((self.count, f, viol))
        self._x[self.count] = np.frombuffer(key, float).copy()
        if self.log:
            self.log(f"evaluation {self.count}: objective {f:.6g}, max constraint violation "
                     f"{viol:.3g}")

    def best(self, feas_tol):
        """The evaluated point with the lowest objective among those violating no constraint by
        more than ``feas_tol`` (or, if none does, the least infeasible one)."""
        feas = [h for h in self.history if h[2] <= feas_tol]
        k = min(feas, key=lambda h: h[1]) if feas else min(self.history, key=lambda h: h[2])
        return self._x[k[0]], k


class _Values(ca.Callback):
    def __init__(self, prob):
        ca.Callback.__init__(self)
        self.prob = prob
        self.construct("values", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.prob.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1) if i == 0 else ca.Sparsity.dense(self.prob.m, 1)

    def eval(self, arg):
        f, g = self.prob.values(np.array(arg[0]))
        return [f, g]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Jacobian(self.prob, name, opts)
        return self._jac


class _Jacobian(ca.Callback):
    def __init__(self, prob, name, opts):
        ca.Callback.__init__(self)
        self.prob = prob
        self.construct(name, opts)

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(self.prob.n, 1), ca.Sparsity.dense(1, 1),
                ca.Sparsity.dense(self.prob.m, 1)][i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.prob.n) if i == 0 else ca.Sparsity.dense(self.prob.m, self.prob.n)

    def eval(self, arg):
        _, _, df, dg = self.prob.grads(np.array(arg[0]))
        return [df.reshape(1, -1), dg]


def minimize(evaluate, x0, lbx, ubx, lbg, ubg, *, max_iter=40, tol=1e-6, feas_tol=1e-6, log=print,
             ipopt_options=None) -> OptimisationResult:
    """Minimise ``f(x)`` subject to ``lbg <= g(x) <= ubg``, ``lbx <= x <= ubx`` with IPOPT.

    ``evaluate(x, gradients)`` returns ``(f, g, df/dx, dg/dx)`` as numpy values (exact
    gradients; ignored when ``gradients`` is false). The objective is scaled by ``1/|f(x0)|``
    (unless that is 0) so that IPOPT's tolerances and barrier parameter mean the same for joules and seconds.

    IPOPT's filter line search is not monotone in the objective (it trades objective against
    infeasibility), and a run stopped by ``max_iter`` may end on a worse iterate than one it
    visited. The result is therefore the best evaluated point that violates no constraint by
    more than ``feas_tol`` when that point beats IPOPT's last iterate (``returned == "best"``,
    and the status says so); the full evaluation history is kept either way."""
    x0 = np.asarray(x0, float)
    lbx, ubx = np.broadcast_to(np.asarray(lbx, float), x0.shape), np.broadcast_to(
        np.asarray(ubx, float), x0.shape)
    n = len(x0)
    m = len(lbg)
    if len(ubg) != m:
        raise GearlibError(f"optimisation: {m} lower but {len(ubg)} upper constraint bounds")
    if np.any(lbx > ubx):
        i = int(np.argmax(lbx > ubx))
        raise GearlibError(f"optimisation: the lower bound of decision variable {i} "
                           f"({lbx[i]:g}) exceeds its upper bound ({ubx[i]:g})")
    if np.any(x0 < lbx) or np.any(x0 > ubx):
        i = int(np.argmax((x0 < lbx) | (x0 > ubx)))
        raise GearlibError(f"optimisation: the start value of decision variable {i} ({x0[i]:g}) "
                           f"lies outside its bounds [{lbx[i]:g}, {ubx[i]:g}]")
    prob = _Problem(evaluate, n, m, lbg, ubg, log)
    f0, g0 = prob.values(x0)
    if not np.isfinite(f0) or not np.all(np.isfinite(g0)):
        raise GearlibError(f"optimisation: the objective or a constraint is not finite at the "
                           f"start point (objective {f0}, constraints {list(g0)})")
    cb = _Values(prob)
    x = ca.MX.sym("x", n)
    f, g = cb(x)
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": int(max_iter),
            "ipopt.tol": tol, "ipopt.acceptable_tol": 10 * tol,
            "ipopt.constr_viol_tol": feas_tol,
            "ipopt.obj_scaling_factor": 1.0 / abs(f0) if abs(f0) > 1e-12 else 1.0,
            # IPOPT's iteration table goes to the process's stdout, so only with the default log
            "ipopt.print_level": 5 if log is print else 0, "print_time": False, "ipopt.sb": "yes"}
    opts.update(ipopt_options or {})
    solver = ca.nlpsol("optimise", "ipopt", {"x": x, "f": f, "g": g}, opts)
    tic = _time.perf_counter()
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    wall = _time.perf_counter() - tic
    st = solver.stats()
    xs = np.array(sol["x"]).ravel()
    fs, gs = prob.values(xs)
    status = str(st.get("return_status", ""))
    success = bool(st.get("success", False))
    returned = "ipopt"
    viol = float(np.max(np.concatenate([[0.0], prob.lbg - gs, gs - prob.ubg])))
    xb, (kb, fb, vb) = prob.best(feas_tol)
    if vb <= feas_tol and (viol > feas_tol or fb < fs):
        xs, returned = xb, "best"
        fs, gs = prob.values(xs)
        status += f"; returned the best feasible evaluated point (evaluation {kb})"
    return OptimisationResult(xs, fs, gs, f0, g0, int(st.get("iter_count", -1)), status, success,
                              prob.count, wall, prob.history, returned)

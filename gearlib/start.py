"""Start values of a run: every variable's value from its start parameter, ``initial_state`` and
what fixes it, and a mode's state from them, with the contradictions between fixed start
values and a mode's rigid constraints found and named."""
from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import ModelError


class StartValues:
    """The start values of a run of the flat system ``flat`` (its modes ``m``, a
    :class:`gearlib.modes.ModeManager`) with parameter values ``pv`` (``given``: which were set)
    and ``initial_state`` ({variable: value})."""

    def __init__(self, flat, m, pv, given, initial_state):
        self.flat, self.m, self.pv, self.given = flat, m, pv, given
        self.initial_state = dict(initial_state or {})
        self.start_source = {}  # variable index -> what fixes its start value (for messages)

    def values(self):
        """Start value of every variable and whether it is fixed (and what fixes it)."""
        flat = self.flat
        n = len(flat.variables)
        V = np.zeros(n)
        fixed = np.zeros(n, dtype=bool)
        pidx = flat.param_index
        bound = {b[0]: k for k, b in enumerate(flat.bound)}
        bvals = None
        self.start_source = {}
        for k, v in enumerate(flat.variables):
            st = v.spec.start
            if isinstance(st, str):
                comp = v.owner
                par = comp._params.get(st) if hasattr(comp, "_params") else None
                if par is None:
                    raise ModelError(f"{comp.describe()}: variable {v.name} has start={st!r}, "
                                     f"which is not one of its parameters")
                name = par.full_name
                if name in pidx:
                    i = pidx[name]
                    if self.given[i]:
                        V[k] = self.pv[i]
                        fixed[k] = True
                        self.start_source[k] = name
                elif name in bound:
                    if bvals is None:
                        bvals = np.array(ca.Function("b", [flat.p], [flat.bound_exprs])(self.pv)).ravel()
                    V[k] = bvals[bound[name]]
                    fixed[k] = True
                    self.start_source[k] = name
            elif st is not None:
                V[k] = float(st)
        for name, value in self.initial_state.items():
            k = self.index(name)
            V[k] = float(value)
            fixed[k] = True
            self.start_source[k] = f"initial_state[{name!r}]"
        return V, fixed

    def index(self, name):
        try:
            return self.m.var_names.index(name)
        except ValueError:
            raise ModelError(f"initial_state: no variable {name!r} in the model") from None

    def describe(self, k, V):
        """``J.w = 5 (from J.w0)``: a fixed start value and where it comes from."""
        v = self.flat.variables[k]
        src = self.start_source.get(k)
        return f"{v.full_name} = {V[k]:.6g}" + (f" (from {src})" if src and src != v.full_name else "")

    def unfix_hint(self, k):
        src = self.start_source.get(k)
        if src is None:
            return "do not fix that start value"
        return f"remove {src}" if src.startswith("initial_state") else f"leave {src} unset"

    def initial_x(self, dae, V, fixed, c):
        """State of ``dae`` from start values.

        Returns ``(x, None)``, or ``(None, why)`` when fixed start values contradict the rigid
        constraints of ``dae``: two rigidly related variables fixed to disagreeing values, or a
        fixed value of a variable that ``dae`` holds constant (a ``Fixed`` flange, a stuck
        element). ``why`` is ``(message, mode_dependent)``."""
        if dae.red.combination:
            return self._initial_x_rows(dae, V, fixed, c)
        flat = self.flat
        red = dae.red
        a_b = self._alias_numeric(dae, c)
        x = np.zeros(dae.nx)
        pos = {v.sym.element_hash(): k for k, v in enumerate(dae.state_vars)}
        chosen = {}
        for k, v in enumerate(flat.variables):
            root, _, _ = red.alias_of[v]
            a, b = a_b[k]
            if root is None:
                if fixed[k] and not abs(V[k] - b) <= 1e-9 * (1 + abs(b)):
                    by = red.fixed_by.get(v) or "a rigid constraint"
                    return None, (f"the fixed start value {self.describe(k, V)} contradicts {by}, "
                                  f"which holds {v.full_name} at {b:.6g}; {self.unfix_hint(k)} "
                                  f"or remove the constraint", " in mode " in by)
                continue
            j = pos.get(root.sym.element_hash())
            if j is None:
                continue
            if fixed[k] and a != 0:
                val = (V[k] - b) / a
                if j in chosen:
                    prev_k, prev = chosen[j]
                    if abs(prev - val) > 1e-9 * (1 + abs(prev)):
                        return None, (f"fixed start values conflict: {self.describe(prev_k, V)} and "
                                      f"{self.describe(k, V)} are rigidly related (gear, connection"
                                      f" or stuck element) but disagree; fix only one of them", True)
                else:
                    chosen[j] = (k, val)
        for j, v in enumerate(dae.state_vars):
            if j in chosen:
                x[j] = chosen[j][1]
            else:
                x[j] = V[self.m.var_index[v.sym.element_hash()]]
        return x, None

    def _alias_numeric(self, dae, c):
        key = "alias_ab"
        fn = dae._fns.get(key)
        if fn is None:
            a = [dae.red.alias_of[v][1] for v in self.flat.variables]
            b = [dae.red.alias_of[v][2] for v in self.flat.variables]
            fn = ca.Function("alias_ab", [self.m.c], [ca.vertcat(*a), ca.vertcat(*b)])
            dae._fns[key] = fn
        A, B = fn(c)
        return list(zip(np.array(A).ravel(), np.array(B).ravel(), strict=True))

    def fixed_rows(self, dae, V, fixed, c):
        """The fixed start values as linear equations in the state of ``dae``: ``((F, rhs,
        ks), None)`` with ``F[i] . x = rhs[i]`` for the fixed variable ``ks[i]``, keeping only
        rows independent of those before (a variable tied to no state, or to an algebraic
        unknown, gives none), or ``(None, why)`` when a fixed value contradicts what ``dae``
        holds constant or the fixed values before it."""
        red = dae.red
        A, B = self._affine_numeric(dae, c)
        F, rhs, ks = [], [], []
        for k in np.nonzero(fixed)[0]:
            v = self.flat.variables[k]
            row, b = A[k], B[k]
            if not row.any():
                if v in red.alias_of and red.alias_of[v][0] is None \
                        and not abs(V[k] - b) <= 1e-9 * (1 + abs(b)):
                    by = red.fixed_by.get(v) or "a rigid constraint"
                    return None, (f"the fixed start value {self.describe(k, V)} contradicts {by}, "
                                  f"which holds {v.full_name} at {b:.6g}; {self.unfix_hint(k)} "
                                  f"or remove the constraint", " in mode " in by)
                continue
            if F:
                w, *_ = np.linalg.lstsq(np.array(F).T, row, rcond=None)
                if np.allclose(np.array(F).T @ w, row, rtol=0, atol=1e-12 * np.abs(row).max()):
                    val = float(w @ np.array(rhs))
                    if abs(val - (V[k] - b)) > 1e-9 * (1 + abs(val)):
                        others = [self.describe(ks[i], V) for i in np.nonzero(np.abs(w) > 1e-12)[0]]
                        return None, (f"fixed start values conflict: {', '.join(others)} and "
                                      f"{self.describe(k, V)} are rigidly related (gears, "
                                      f"planetary sets, connections or stuck elements) but "
                                      f"disagree; fix fewer of them", True)
                    continue
            F.append(row)
            rhs.append(V[k] - b)
            ks.append(k)
        return (np.array(F).reshape(len(F), dae.nx), np.array(rhs), ks), None

    def _initial_x_rows(self, dae, V, fixed, c):
        """:meth:`initial_x` for a mode with variables tied to several states: the state
        nearest the start values of the states that meets every fixed start value,
        ``x = x_s + F^+ (rhs - F x_s)``."""
        rows, why = self.fixed_rows(dae, V, fixed, c)
        if rows is None:
            return None, why
        F, rhs, _ = rows
        xs = self._state_starts(dae, V)
        if not len(rhs):
            return xs, None
        return xs + np.linalg.pinv(F) @ (rhs - F @ xs), None

    def x0_jacobian(self, dae, c, iw):
        """d x0 / d p[iw] of the state :meth:`initial_x` gives ``dae`` with the constants ``c``:
        through the fixed start values that are parameters (``J.w0``) and through the
        coefficients of the rigid relations (a gear ratio carries a fixed speed to the state on
        the other side). With ``F x0 = r`` (the independent fixed rows, ``x0 - x_s`` in the
        range of ``F^T``, ``F^T lam = x0 - x_s``): ``dx0 = P (dr - dF x0) + (I - P F) dF^T lam``,
        ``P = F^+``."""
        flat = self.flat
        V, fixed = self.values()
        rows, why = self.fixed_rows(dae, V, fixed, c)
        if rows is None:
            raise ModelError(why[0])
        F, rhs, ks = rows
        out = np.zeros((dae.nx, len(iw)))
        if not ks:
            return out
        x0, _ = self.initial_x(dae, V, fixed, c)
        dA, dB = self._affine_jacobian(dae, c, ks)  # (len ks, nx, np), (len ks, np)
        dv = np.zeros((len(ks), flat.p.numel()))
        for i, k in enumerate(ks):
            src = self.start_source.get(k)
            if src in flat.param_index:
                dv[i, flat.param_index[src]] = 1.0
            elif src in self._bound_index():
                dv[i] = self._bound_jacobian()[self._bound_index()[src]]
        P = np.linalg.pinv(F)
        lam = np.linalg.lstsq(F.T, x0 - self._state_starts(dae, V), rcond=None)[0]
        proj = np.eye(dae.nx) - P @ F
        for col, i in enumerate(iw):
            dF = dA[:, :, i]
            out[:, col] = P @ (dv[:, i] - dB[:, i] - dF @ x0) + proj @ (dF.T @ lam)
        return out

    def _state_starts(self, dae, V):
        return np.array([V[self.m.var_index[v.sym.element_hash()]] for v in dae.state_vars])

    def _bound_index(self):
        return {b[0]: k for k, b in enumerate(self.flat.bound)}

    def _bound_jacobian(self):
        flat = self.flat
        return np.array(ca.Function("bj", [flat.p], [ca.densify(ca.jacobian(
            flat.bound_exprs, flat.p))])(self.pv))

    def _affine_rows(self, dae):
        """Each variable's row and offset in the state of ``dae`` as SX in the constants (see
        :meth:`_affine_numeric`)."""
        red, nx = dae.red, dae.nx
        pos = {v.sym.element_hash(): j for j, v in enumerate(dae.state_vars)}
        rows, offs = [], []
        for v in self.flat.variables:
            if v in red.combination:
                terms, b = red.combination[v]
            else:
                root, a, b = red.alias_of[v]
                terms = ((root, a),) if root is not None else ()
            row = [ca.SX(0)] * nx
            idx = [pos.get(r.sym.element_hash()) for r, _ in terms]
            if None not in idx:
                for j, (_, a) in zip(idx, terms, strict=True):
                    row[j] = row[j] + a
            rows.append(ca.horzcat(*row) if nx else ca.SX(1, 0))
            offs.append(b if None not in idx else ca.SX(0))
        return ca.vertcat(*rows), ca.vertcat(*offs)

    def _affine_jacobian(self, dae, c, ks):
        A, B = self._affine_rows(dae)
        Ak = A[ks, :]
        Bk = B[ks]
        p = self.m.c[:self.flat.p.numel()]
        fn = ca.Function("daff", [self.m.c], [ca.densify(ca.jacobian(ca.vec(Ak.T), p)),
                                              ca.densify(ca.jacobian(Bk, p))])
        jA, jB = (np.array(o) for o in fn(c))
        return jA.reshape(len(ks), dae.nx, -1), jB

    def _affine_numeric(self, dae, c):
        """Each variable as ``A[k] . x + B[k]`` in the state of ``dae`` (a row of zeros where it
        depends on no state or on an algebraic unknown)."""
        key = "affine_AB"
        fn = dae._fns.get(key)
        if fn is None:
            fn = ca.Function(key, [self.m.c], list(self._affine_rows(dae)))
            dae._fns[key] = fn
        A, B = fn(c)
        return np.array(A).reshape(len(self.flat.variables), dae.nx), np.array(B).ravel()

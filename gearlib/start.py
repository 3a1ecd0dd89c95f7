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
        return list(zip(np.array(A).ravel(), np.array(B).ravel()))

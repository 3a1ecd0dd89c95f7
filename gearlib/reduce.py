"""Reduction of a flat equation system to semi-explicit index-1 form.

1. **Linear alias pass.** Every equation that, after substituting the aliases found so far, is
   linear in at most two unknowns with time-constant coefficients (expressions of parameters and
   held mode values) is consumed: one unknown is expressed as ``u = a * root + b``. Gears
   (``phi_a = ratio * phi_b``), connections, sign flips and stuck clutches (``phi_b = phi_a +
   offset``) are all the same case. A rigid constraint in three or more differentiated unknowns
   (a planetary set, ``(1 + ratio) phi_c = phi_s + ratio phi_r``; a gear on a moving support)
   eliminates one of them as an affine combination ``u = sum_k a_k root_k + b``; an equation in
   three or more unknowns that is no such constraint (a torque balance) is left to step 4.
   Derivatives follow: if ``u = sum_k a_k r_k + b`` with constant ``a_k, b`` then ``der(u) =
   sum_k a_k der(r_k)``, which may merge further classes; the pass repeats to a fixed point.
2. **State selection.** A root variable whose derivative appears is a state.
3. **Structure.** The remaining equations must match the remaining unknowns one to one
   (maximum bipartite matching); otherwise the error names the unmatched equations/variables.
4. **Block-triangular solve.** Strongly connected blocks in dependency order; a block that is
   linear in its unknowns is solved symbolically, a nonlinear one, and one unknown whose
   coefficient depends on the states, stays implicit (an algebraic variable for IDAS).

Step 1 is :mod:`gearlib.aliases`; steps 2-4 are :class:`BlockSolve`.

The result is ``x' = f(x, z, c, t)``, ``0 = g(x, z, c, t)`` plus an expression for every variable.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .aliases import COMBO, AliasState
from .errors import StructureError
from .flatten import pretty
from .structure import maximum_matching, strongly_connected_blocks
from .symbolic import Var, substitute

#: largest linear block solved symbolically; larger ones stay implicit
MAX_SYMBOLIC_BLOCK = 60


class Reduced:
    """Result of :func:`reduce_equations` (see module docstring)."""

    def __init__(self):
        self.states = []  # Var of each state, in order
        self.x = None  # SX vector of state symbols
        self.xdot = None  # SX vector, derivative of each state
        self.z = None  # SX vector of implicit algebraic unknowns
        self.alg = None  # SX vector of residuals for z
        self.z_names = []
        self.value = {}  # Var -> SX expression of the variable (in x, z, constants, time)
        self.der_value = {}  # Var -> SX expression of its derivative, where known
        self.alias_of = {}  # Var -> (root Var or None, a, b): var = a * root + b
        # Var -> (((root Var, a), ...), b): var = sum a_k root_k + b, for the variables that a
        # constraint in three or more unknowns (a planetary set, a gear on a moving support)
        # expresses through several roots; those have no alias_of entry
        self.combination = {}
        self.fixed_by = {}  # Var made constant -> origin of the equation that fixes it
        # decisions taken from the parameter values at build time, checked for each run:
        self.assumed_zero = []  # (coefficient, origin, equation text): dropped as zero
        self.divisors = []  # (coefficient, origin, equation text, unknown): divided by
        self.position_states = []  # indices of states whose derivative is another state


def reduce_equations(equations, variables, constants, const_values, names, what="model"):
    """Reduce ``equations`` (list of :class:`Equation`) in the unknowns ``variables`` (Vars).

    ``constants`` is an SX vector of the time-constant symbols (free parameters and held mode
    values), ``const_values`` their numeric values (used only to decide whether a coefficient is
    zero), ``names`` maps symbol hashes to full names for messages.
    """
    st = AliasState(variables, constants, const_values, names, what)
    return BlockSolve(st, st.eliminate(equations)).run()


class BlockSolve:
    """Steps 2-4 of the reduction (module docstring) for the alias state ``st`` (a
    :class:`gearlib.aliases.AliasState` after its pass) and the equations ``pending`` it left."""

    def __init__(self, st: AliasState, pending):
        self.st, self.pending = st, list(pending)
        self.what, self.names = st.what, st.names
        n = len(st.usym)
        self.info = [st.find(i) for i in range(n)]
        roots = [i for i in range(n) if self.info[i][0] == i]
        # states: root variables with a derivative symbol
        self.state_ids = [i for i in roots if isinstance(st.uvar[i], Var) and i in st.der_id]
        state_set = set(self.state_ids)
        self.unknown_ids = [i for i in roots if i not in state_set]
        self.solved = {}  # unknown id -> expression
        self.z_syms, self.z_names, self.alg = [], [], []

    def run(self) -> Reduced:
        """State selection, structural check and block-triangular solve."""
        residuals = self._residuals()
        col = {i: k for k, i in enumerate(self.unknown_ids)}
        incidence = [sorted({col[j] for j in self.st.unknown_ids(r) if j in col})
                     for r in residuals]
        self.check_structure(residuals, incidence)
        eq_to_var, var_to_eq = maximum_matching(len(residuals), len(self.unknown_ids), incidence)
        if any(v == -1 for v in eq_to_var) or any(e == -1 for e in var_to_eq):
            self.structure_error(residuals, eq_to_var, var_to_eq)
        # dependency graph between equations: eq i needs the unknown solved by eq j
        succ = [[var_to_eq[c] for c in incidence[i] if var_to_eq[c] != i]
                for i in range(len(residuals))]
        for block in strongly_connected_blocks(len(residuals), succ):
            self._solve_block(block, [self.unknown_ids[eq_to_var[i]] for i in block], residuals)
        return self._assemble()

    def _residuals(self):
        """The equations left, with the aliases substituted."""
        st, info = self.st, self.info
        if not self.pending:
            return []
        res = ca.vertcat(*[e.res for e in self.pending])
        nonroot = [i for i in range(len(st.usym)) if info[i][0] != i]
        if nonroot:
            res = substitute(res, ca.vertcat(*[st.usym[i] for i in nonroot]),
                             ca.vertcat(*[self._alias_sx(i) for i in nonroot]))
        return ca.vertsplit(res)

    def _alias_sx(self, i):
        r, a, b = self.info[i]
        if r == -1:
            return b
        if r == COMBO:
            return self.st.affine(i)
        return a * self.st.usym[r] + b

    def _solve_block(self, block, uids, residuals):
        """Solve one strongly connected block: symbolically if linear (and, for one unknown, with
        a coefficient free of the states), else as implicit unknowns."""
        st = self.st
        rs = [self._subst_solved(residuals[i]) for i in block]
        uv = ca.vertcat(*[st.usym[u] for u in uids])
        rv = ca.vertcat(*rs)
        A = ca.jacobian(rv, uv)
        linear = not ca.depends_on(A, uv)
        if linear and len(uids) == 1 and not st.only_constants(A):
            # a coefficient that varies along the motion (y (2 + u) = 1): solved by IDAS, so
            # that where it vanishes the integration fails with the time and state instead of
            # dividing by zero
            linear = False
        if not (linear and len(uids) <= MAX_SYMBOLIC_BLOCK):
            for u, r in zip(uids, rs, strict=True):
                self.z_syms.append(st.usym[u])
                self.z_names.append(st.name(u))
                self.alg.append(r)
            return
        b = substitute(rv, uv, ca.DM.zeros(len(uids)))
        if len(uids) == 1:
            eq = self.pending[block[0]]
            text = pretty(residuals[block[0]], self.names)
            if st.only_constants(A) and not abs(st.num(A)) > 1e-300:
                raise StructureError(
                    f"{self.what}: the equation from {eq.origin} ({text} = 0) is the only one "
                    f"left for {st.name(uids[0])}, but its coefficient {pretty(A, self.names)} is "
                    f"0 with the parameter values given, so it does not determine it. Check the "
                    f"parameters of {eq.origin} (a zero damping or stiffness where that quantity "
                    f"is needed).")
            st._divides(A, eq, uids[0], text)
            sol = [-b / A]
        else:
            self._check_nonsingular(A, block, uids)
            sol = ca.vertsplit(ca.solve(A, -b))
        for u, s in zip(uids, sol, strict=True):
            self.solved[u] = ca.SX(s)

    def _subst_solved(self, r):
        st = self.st
        ids = [i for i in st.unknown_ids(r) if i in self.solved]
        if not ids:
            return r
        return substitute(r, ca.vertcat(*[st.usym[i] for i in ids]),
                          ca.vertcat(*[self.solved[i] for i in ids]))

    def _value(self, i):
        """Variable ``i`` in the states, the implicit unknowns, constants and time."""
        r, a, b = self.info[i]
        if r == -1:
            return b
        if r == COMBO:
            terms, b = self.st.express(i)
            e = b
            for rr, aa in terms:
                e = aa * self._root_value(rr) + e
            return e
        return a * self._root_value(r) + b

    def _root_value(self, i):
        return self.solved[i] if i in self.solved else self.st.usym[i]  # state or implicit

    def _assemble(self):
        st, info, state_ids = self.st, self.info, self.state_ids
        out = Reduced()
        out.x = ca.vertcat(*[st.usym[i] for i in state_ids]) if state_ids else ca.SX(0, 1)
        out.states = [st.uvar[i] for i in state_ids]
        out.z = ca.vertcat(*self.z_syms) if self.z_syms else ca.SX(0, 1)
        out.z_names = self.z_names
        out.alg = ca.vertcat(*self.alg) if self.alg else ca.SX(0, 1)
        out.assumed_zero = list(st.assumed_zero)
        out.divisors = list(st.divisors)
        xdot = [self._value(st.der_id[i]) for i in state_ids]
        out.xdot = ca.vertcat(*xdot) if xdot else ca.SX(0, 1)
        for i, ent in enumerate(st.uvar):
            if not isinstance(ent, Var):
                continue
            out.value[ent] = self._value(i)
            r, a, b = info[i]
            if r == COMBO:
                terms, b = st.express(i)
                out.combination[ent] = (tuple((st.uvar[rr], aa) for rr, aa in terms), b)
            else:
                out.alias_of[ent] = (st.uvar[r] if r != -1 else None, a, b)
            if r == -1:
                out.fixed_by[ent] = st.const_origin.get(i)
            if i in st.der_id:
                out.der_value[ent] = self._value(st.der_id[i])
        state_index = {st.usym[i].element_hash(): k for k, i in enumerate(state_ids)}
        for k in range(len(state_ids)):
            d = out.xdot[k]
            if d.is_symbolic() and d.element_hash() in state_index:
                out.position_states.append(k)
        return out

    # ---- diagnostics -------------------------------------------------------------------------
    def _check_nonsingular(self, A, block, uids):
        st = self.st
        if not st.only_constants(A):
            return
        An = np.array(ca.evalf(substitute(A, st.consts, ca.DM(st.const_values))))
        if np.linalg.matrix_rank(An) < An.shape[0]:
            eqs = "; ".join(self.pending[i].describe() for i in block[:6])
            raise StructureError(
                f"{self.what}: the linear system for {', '.join(st.name(u) for u in uids[:8])} "
                f"is singular (e.g. torques in a rigid loop are statically indeterminate). "
                f"Equations: {eqs}")

    def check_structure(self, residuals, incidence):
        st = self.st
        for k, inc in enumerate(incidence):
            if inc:
                continue
            text = pretty(residuals[k], self.names)
            on = [st.name(i) for i in self.state_ids if ca.depends_on(residuals[k], st.usym[i])]
            if on:
                raise StructureError(
                    f"{self.what}: the equation from {self.pending[k].origin} ({text} = 0) "
                    f"constrains the states {', '.join(on)} (a high-index constraint). "
                    f"gearlib eliminates rigid constraints among states when they are linear "
                    f"with time-constant coefficients (gears, planetary sets, gears on moving "
                    f"supports, stuck clutches); this one is not. Connect the bodies through "
                    f"a compliance (a stiff SpringDamper), or write the constraint linearly "
                    f"with coefficients that depend only on parameters.")
            st.redundant(self.pending[k], residuals[k])

    def structure_error(self, residuals, eq_to_var, var_to_eq):
        st, unknown_ids = self.st, self.unknown_ids
        n_eq, n_var = len(residuals), len(unknown_ids)
        lines = [f"{self.what}: the equations do not determine the unknowns one to one "
                 f"({n_eq} equations, {n_var} unknowns after alias elimination)."]
        free_vars = [unknown_ids[c] for c in range(n_var) if var_to_eq[c] == -1]
        extra_eqs = [i for i in range(n_eq) if eq_to_var[i] == -1]
        if free_vars:
            lines.append("Under-determined: no equation left for " + "; ".join(
                " = ".join(st.members(u)[:4]) for u in free_vars[:10])
                + ". Is a port or input unconnected, a reference (ground, support) missing?")
        if extra_eqs:
            lines.append("Over-determined: too many equations among " + "; ".join(
                f"{self.pending[i].origin}: {pretty(residuals[i], self.names)} = 0"
                for i in extra_eqs[:10]))
        raise StructureError("\n".join(lines))

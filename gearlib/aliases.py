"""The alias pass of the reduction (:mod:`gearlib.reduce`, step 1): classes of unknowns tied by
linear relations with time-constant coefficients.

:class:`AffineClasses` is a union-find whose links are affine maps: every unknown is a root, a
constant, ``u = a * root + b`` or, where a rigid constraint ties three or more differentiated
unknowns (a planetary set, a gear on a moving support), ``u = sum_k a_k root_k + b``
(:data:`COMBO`). :class:`AliasState` runs the pass over equations: it consumes each equation
that is such a relation, propagates the relations to the derivatives, and records what the
pass assumed of the parameter values (coefficients taken as zero, coefficients divided by),
which each run checks.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import StructureError
from .flatten import Equation, pretty
from .symbolic import DerMarker, Var, lookup, substitute

_ONE = ca.SX(1)
_ZERO = ca.SX(0)
#: ``parent`` code of an unknown eliminated as an affine combination of two or more others
COMBO = -2


def _mul(a, b):
    if a.is_one():
        return b
    if b.is_one():
        return a
    return ca.simplify(a * b)


def _axpb(a, x, b):
    """a * x + b with shortcuts for the common 1 and 0."""
    if x.is_zero():
        return b
    ax = x if a.is_one() else a * x
    return ax if b.is_zero() else ca.simplify(ax + b)


class AffineClasses:
    """Unknowns (variables and the derivative symbols that appear) in classes of affine
    relations, with the constants' symbols ``constants`` and build-time values
    ``const_values`` that decide whether a coefficient is zero."""

    def __init__(self, constants, const_values, names):
        self.names = names
        self.const_hashes = {s.element_hash() for s in ca.vertsplit(constants)}
        self.consts = constants
        self.const_values = np.asarray(const_values, dtype=float)
        self.usym = []
        self.parent = []  # None (a root), (root, a, b), (-1, 0, b) or (COMBO, terms, b)
        self.uvar = []  # Var for variables; DerMarker for derivative symbols
        self.uprio = []
        self.uid = {}
        self.der_id = {}  # var id -> id of its derivative symbol
        self.der_of = {}  # der id -> var id
        self.const_origin = {}  # id of a constant unknown -> origin of the equation fixing it

    def _copy_classes(self, c):
        """Give the clone ``c`` its own copies of the classes."""
        for k in ("usym", "parent", "uvar", "uprio"):
            setattr(c, k, list(getattr(self, k)))
        for k in ("uid", "der_id", "der_of", "const_origin"):
            setattr(c, k, dict(getattr(self, k)))

    def _add_unknown(self, sym, entry, prio):
        i = len(self.usym)
        self.usym.append(sym)
        self.parent.append(None)
        self.uvar.append(entry)
        self.uprio.append(prio)
        self.uid[sym.element_hash()] = i
        return i

    def _add_der(self, vid):
        if vid in self.der_id:
            return self.der_id[vid]
        var = self.uvar[vid]
        d = self._add_unknown(var.der_sym, DerMarker(var), -1)
        self.der_id[vid] = d
        self.der_of[d] = vid
        return d

    def name(self, i):
        return self.names.get(self.usym[i].element_hash(), str(self.usym[i]))

    def find(self, i):
        """(root, a, b) with u_i = a * u_root + b; root -1 means u_i = b (a constant), root
        :data:`COMBO` that u_i is a combination of several roots (see :meth:`express`)."""
        path = []
        j = i
        while True:
            p = self.parent[j]
            if p is None or p[0] < 0:
                break
            path.append(j)
            j = p[0]
        if self.parent[j] is not None and self.parent[j][0] == COMBO:
            self._resolve(j)
            if self.parent[j][0] == COMBO:
                return (COMBO, None, None)
            return self.find(i)
        acc = self.parent[j] if self.parent[j] is not None else (j, _ONE, _ZERO)
        if acc[0] == -1 and path:
            origin = self.const_origin.get(j)
            for k in path:
                self.const_origin[k] = origin
        for k in reversed(path):
            _, a1, b1 = self.parent[k]
            r, a2, b2 = acc
            b = _axpb(a1, b2, b1)
            acc = (-1, _ZERO, b) if r == -1 else (r, _mul(a1, a2), b)
            self.parent[k] = acc
        return acc

    def express(self, i):
        """``u_i = sum_k a_k u_(r_k) + b`` over the current roots: ``([(r_k, a_k), ...], b)``
        (no terms: a constant)."""
        r, a, b = self.find(i)
        if r == -1:
            return [], b
        if r >= 0:
            return [(r, a)], b
        p = self.parent[i]
        if p[0] == COMBO:
            return list(p[1]), p[2]
        j, a1, b1 = p
        terms, b2 = self.express(j)
        return [(rr, _mul(a1, cc)) for rr, cc in terms], _axpb(a1, b2, b1)

    def _resolve(self, j):
        """Re-express the combination that eliminated ``j`` in the current roots; one left with
        a single root (or none) becomes a plain alias (or constant)."""
        _, terms, b = self.parent[j]
        acc, order = {}, []
        for u, c in terms:
            sub, bu = self.express(u)
            b = _axpb(c, bu, b)
            for rr, cc in sub:
                if rr not in acc:
                    order.append(rr)
                    acc[rr] = _mul(c, cc)
                else:
                    acc[rr] = ca.simplify(acc[rr] + _mul(c, cc))
        out = tuple((rr, acc[rr]) for rr in order if not acc[rr].is_zero())
        if len(out) >= 2:
            self.parent[j] = (COMBO, out, b)
        elif out:
            self.parent[j] = (out[0][0], out[0][1], b)
        else:
            self.parent[j] = (-1, ca.SX(0), b)

    def affine(self, i):
        """u_i as an SX expression in the current roots."""
        terms, b = self.express(i)
        e = b
        for r, a in terms:
            e = _axpb(a, self.usym[r], e)
        return e

    def num(self, expr):
        expr = ca.SX(expr)
        if expr.is_constant():
            return float(ca.evalf(expr))
        v = ca.evalf(substitute(expr, self.consts, ca.DM(self.const_values)))
        return float(v)

    def only_constants(self, expr):
        for s in ca.symvar(expr):
            if s.element_hash() not in self.const_hashes:
                return False
        return True

    def unknown_ids(self, expr):
        out = []
        for s in ca.symvar(expr):
            i = self.uid.get(s.element_hash())
            if i is not None:
                out.append(i)
        return out
    def members(self, root):
        return [self.name(i) for i in self._class_of(root)]

    def _class_of(self, root):
        """The unknowns whose value depends on ``root``."""
        out = []
        for i in range(len(self.usym)):
            r = self.find(i)[0]
            if r == root or (r == COMBO and any(rr == root for rr, _ in self.express(i)[0])):
                out.append(i)
        return out


class AliasState(AffineClasses):
    """The alias pass over the unknowns of ``variables``; can be cloned, so the
    mode-independent equations are eliminated once and each mode continues from there."""

    def __init__(self, variables, constants, const_values, names, what):
        super().__init__(constants, const_values, names)
        self.what = what
        self.propagated = set()
        self.verdict = {}  # id(Equation) -> roots tuple for which it is known not to be an alias
        self.link_origin = {}  # id of an aliased unknown -> origin of the equation that aliased it
        self.prefer = {}  # id(Equation) -> the unknown it eliminates when it can (a derivative)
        self.assumed_zero = []  # (coefficient, origin, text): symbolic, 0 at build time, dropped
        self.divisors = []  # (coefficient, origin, text, unknown name): symbolic, divided by
        # a loop of mode-independent rigid relations (gears, connections) that forces its
        # kinematic variables to constants is a jammed mechanism: an error; within a mode (two
        # stuck clutches across different ratios: a tie-up) it is physics, checked at run time
        self.jam_is_error = True
        self.holds = {}  # hash of a held symbol -> its Hold's Equation
        self.splits = []  # torque-split equations that replace redundant holds, to be reduced
        for v in variables:
            self._add_unknown(v.sym, v, v.spec.state)

    def clone(self, what=None):
        c = object.__new__(AliasState)
        c.__dict__.update(self.__dict__)
        self._copy_classes(c)
        c.splits = list(self.splits)
        for k in ("verdict", "link_origin", "holds", "prefer"):
            setattr(c, k, dict(getattr(self, k)))
        c.propagated = set(self.propagated)
        c.assumed_zero = list(self.assumed_zero)
        c.divisors = list(self.divisors)
        if what is not None:
            c.what = what
        c.jam_is_error = False
        return c

    def register(self, equations):
        """Add the derivative symbols that ``equations`` use to the unknowns, and note the
        holds among them."""
        for eq in equations:
            if eq.hold is not None:
                self.holds[eq.hold[0].element_hash()] = eq
            for s in ca.symvar(eq.res):
                h = s.element_hash()
                if h not in self.uid and h not in self.const_hashes:
                    entry = lookup(s)
                    if isinstance(entry, DerMarker) and entry.var.sym.element_hash() in self.uid:
                        self._add_der(self.uid[entry.var.sym.element_hash()])

    def eliminate(self, equations):
        """Alias pass and derivative propagation to a fixed point; returns the equations left."""
        self.register(equations)
        pending = self.alias_pass(list(equations))
        while True:
            new = self.propagate_derivatives(self.propagated)
            if not new:
                return pending
            pending = self.alias_pass(new + pending)

    # ---- the alias pass ----------------------------------------------------------------------
    def alias_pass(self, pending):
        """Consume alias equations from ``pending`` (list of Equation); return the rest."""
        changed = True
        while changed:
            changed = False
            rest = []
            for eq in pending:
                if self.try_alias(eq):
                    changed = True
                else:
                    rest.append(eq)
            pending = rest + self.splits
            self.splits = []
        return pending

    def try_alias(self, eq):
        ids = self.unknown_ids(eq.res)
        found = [self.find(i) for i in ids]
        roots = sorted({f[0] for f in found if f[0] != -1})
        if len(roots) > 2 or COMBO in roots:
            if COMBO not in roots and id(eq) not in self.prefer and \
                    not all(r in self.der_id for r in roots):
                return False  # a torque balance, not a rigid constraint: the block solve's
            return self.try_combination(eq, ids)
        key = tuple(roots)
        if self.verdict.get(id(eq)) == key:
            return False  # already known not to be an alias in these roots
        # express the residual in the roots
        moved = [(i, f) for i, f in zip(ids, found, strict=True) if f[0] != i]
        if moved:
            subs_from = ca.vertcat(*[self.usym[i] for i, _ in moved])
            subs_to = ca.vertcat(*[(f[1] * self.usym[f[0]] + f[2]) if f[0] != -1 else f[2]
                                   for _, f in moved])
            r = substitute(eq.res, subs_from, subs_to)
        else:
            r = eq.res
        lin = self._coefficients(r, roots)
        if lin is None:
            self.verdict[id(eq)] = key
            return False
        coef, c0 = lin
        nz = [k for k in range(len(coef)) if abs(self.num(coef[k])) > 1e-300]
        if not nz:
            self.share(eq, c0) or self.redundant(eq, c0)
            return True
        if len(nz) == 1:
            k = nz[0]
            others = [m for m in range(len(coef)) if m != k]
            if others:
                if not all(self._symbolic(coef[m]) for m in others):
                    # the other root has a zero coefficient: not an alias of it
                    self.verdict[id(eq)] = key
                    return False
                # a parameter-dependent coefficient that is 0 with the given values (a damper
                # with d = 0): its term is absent, and the equation fixes the other root (the
                # structure then depends on that value: checked for each run)
                for m in others:
                    self.assumed_zero.append((coef[m], eq.origin, pretty(eq.res, self.names)))
            if self.jam_is_error and sum(1 for f in found if f[0] == roots[k]) >= 2:
                self.jammed(eq, roots[k], ca.simplify(-c0 / coef[k]))
            self._divides(coef[k], eq, roots[k])
            self.parent[roots[k]] = (-1, ca.SX(0), ca.simplify(-c0 / coef[k]))
            # report the source of the value, not the connection that carried it
            inherited = [self.const_origin.get(i) for i, f in zip(ids, found, strict=True) if f[0] == -1]
            self.const_origin[roots[k]] = next((o for o in inherited if o),
                                               getattr(eq, "source", None) or eq.origin)
            return True
        return self._link(eq, roots, coef, c0)

    def _coefficients(self, r, roots):
        """``r = sum_k coef_k root_k + c0``: ``(coef, c0)`` if ``r`` is linear in the roots
        with time-constant coefficients, else None."""
        rsyms = [self.usym[k] for k in roots]
        if not rsyms:
            return ([], r) if self.only_constants(r) else None
        rv = ca.vertcat(*rsyms)
        J = ca.jacobian(r, rv)
        c0 = substitute(r, rv, ca.DM.zeros(len(rsyms)))
        if not (self.only_constants(J) and self.only_constants(c0)):
            return None
        return [J[k] for k in range(len(rsyms))], c0

    def _link(self, eq, roots, coef, c0):
        """Two roots: keep the one preferred as state (higher priority, then earlier)."""
        r0, r1 = roots
        keep, drop = (r0, r1) if (self.uprio[r0], -r0) >= (self.uprio[r1], -r1) else (r1, r0)
        ck, cd = (coef[0], coef[1]) if keep == r0 else (coef[1], coef[0])
        self._divides(cd, eq, drop)
        a = ca.simplify(-ck / cd)
        b = ca.simplify(-c0 / cd)
        self.parent[drop] = (keep, a, b)
        self.link_origin[drop] = eq.origin
        return True

    def try_combination(self, eq, ids):
        """``eq`` in three or more roots (or through a combination): a rigid constraint among
        differentiated variables (a gear on a moving support, a planetary set: ``sum_k n_k
        phi_k = const``), or the derivative of one, is consumed if it is linear with
        time-constant coefficients, eliminating one root as the affine combination of the
        others. Other equations in three or more unknowns (torque balances) are left to the
        block-triangular solve."""
        exprs = {i: self.express(i) for i in ids}
        roots = sorted({r for terms, _ in exprs.values() for r, _ in terms})
        if id(eq) not in self.prefer and not all(r in self.der_id for r in roots):
            return False  # not a rigid constraint of differentiated variables: solved later
        key = tuple(roots)
        if self.verdict.get(id(eq)) == key:
            return False
        r = substitute(eq.res, ca.vertcat(*[self.usym[i] for i in ids]),
                       ca.vertcat(*[self.affine(i) for i in ids]))
        lin = self._coefficients(r, roots)
        if lin is None:
            self.verdict[id(eq)] = key
            return False
        coef, c0 = [ca.simplify(c) for c in lin[0]], lin[1]
        nz = [k for k in range(len(coef)) if abs(self.num(coef[k])) > 1e-300]
        for k in range(len(coef)):
            if k not in nz and self._symbolic(coef[k]):
                self.assumed_zero.append((coef[k], eq.origin, pretty(eq.res, self.names)))
        if not nz:
            self.share(eq, c0) or self.redundant(eq, c0)
            return True
        prefer = self.prefer.get(id(eq))
        drop = next((k for k in nz if roots[k] == prefer), None)
        if drop is None:  # the root least preferred as a state (lower priority, then later)
            drop = min(nz, key=lambda k: (self.uprio[roots[k]], -roots[k]))
        d, cd = roots[drop], coef[drop]
        b = ca.simplify(-c0 / cd)
        if len(nz) == 1:
            if self.jam_is_error and sum(1 for i in ids if any(
                    rr == d for rr, _ in exprs[i][0])) >= 2:
                self.jammed(eq, d, b)
            self._divides(cd, eq, d)
            self.parent[d] = (-1, ca.SX(0), b)
            inherited = [self.const_origin.get(i) for i in ids if not exprs[i][0]]
            self.const_origin[d] = next((o for o in inherited if o),
                                        getattr(eq, "source", None) or eq.origin)
            return True
        self._divides(cd, eq, d)
        terms = tuple((roots[k], ca.simplify(-coef[k] / cd)) for k in nz if k != drop)
        self.parent[d] = (COMBO, terms, b) if len(terms) >= 2 else (terms[0][0], terms[0][1], b)
        self.link_origin[d] = eq.origin
        return True

    def _symbolic(self, coef):
        """Whether a coefficient depends on parameters (so its value may change per run)."""
        return not ca.SX(coef).is_constant()

    def _divides(self, coef, eq, uid, text=None):
        """Note a division by a parameter-dependent coefficient, to be checked for each run's
        parameters."""
        if self._symbolic(coef):
            self.divisors.append((ca.SX(coef), eq.origin, text or pretty(eq.res, self.names),
                                  self.name(uid)))

    def jammed(self, eq, root, value):
        """``eq`` closes a loop of rigid relations whose ratios do not agree around it. If the
        loop holds a variable whose derivative is used (an angle or a speed), the mechanism jams;
        otherwise (accelerations and torques of a chain) the pass has merely solved a linear
        system."""
        members = self._class_of(root)
        if not any(i in self.der_id for i in members):  # nothing differentiated: a linear solve
            return
        origins = []
        for i in members:
            o = self.link_origin.get(i)
            if o and o not in origins:
                origins.append(o)
        if eq.origin not in origins:
            origins.append(eq.origin)
        comps = [o for o in origins if not o.startswith("connection")] or origins
        try:
            val = f"{self.num(value):.6g}"
        except Exception:  # noqa: BLE001 - only for the message
            val = pretty(value, self.names)
        raise StructureError(
            f"{self.what}: a rigid loop jams: the equation from {eq.origin} "
            f"({pretty(eq.res, self.names)} = 0) closes a loop of rigid relations through "
            f"{', '.join(comps[:8])} whose ratios do not agree around it, so "
            f"{', '.join(self.name(i) for i in members[:4])} would be held at {val} (the mechanism "
            f"cannot move). Check the gear ratios in the loop, or remove one of its branches "
            f"(or join it through a compliance such as a SpringDamper).")

    def share(self, eq, c0):
        """A hold implied by others closes a loop of stuck elements, ``sum_j n_j h_j = const``
        with ``n_j = d c0 / d(held value j)``: the loop's torque is shared as by torsional
        springs of stiffness proportional to the capacities, ``sum_j n_j reaction_j / capacity_j
        = 0`` (see :class:`gearlib.component.Hold`). Queues that equation in place of ``eq``
        and returns True; False if ``eq`` is no such hold."""
        if eq.hold is None or eq.hold[1] is None:
            return False
        loop = []
        for heq in self.holds.values():
            n = ca.jacobian(c0, heq.hold[0])
            if not self.only_constants(n) or abs(self.num(n)) <= 1e-300:
                continue
            if heq.hold[1] is None:
                return False
            loop.append((ca.simplify(n), heq))
        if len(loop) < 2 or not any(heq is eq for _, heq in loop):
            return False
        res = ca.SX(0)
        for n, heq in loop:
            res = res + n * heq.hold[1] / heq.hold[2]
        who = ", ".join(heq.origin.split(" in mode")[0] for _, heq in loop)
        self.splits.append(Equation(res, f"stuck {who} (a loop: torque shared in proportion to "
                                    f"capacity)", "sum n_j reaction_j / capacity_j = 0"))
        return True

    def redundant(self, eq, c0):
        """An equation left with no unknown: redundant or contradictory."""
        text = pretty(eq.res, self.names)
        fixed_by = []
        for i in self.unknown_ids(eq.res):
            if self.find(i)[0] == -1:
                o = self.const_origin.get(i)
                if o and o not in fixed_by and o != eq.origin:
                    fixed_by.append(o)
        by = (f" Its variables are already fixed by {' and '.join(fixed_by)}." if fixed_by else "")
        if eq.text == "unconnected: zero flow":
            setter = " and ".join(fixed_by) or "another equation"
            raise StructureError(
                f"{self.what}: {eq.origin} is connected to nothing, so it carries no flow "
                f"({text} = 0: an open port transmits no torque, force, current or heat), but "
                f"{setter} sets that flow. Connect {eq.origin} to what it acts on, or remove "
                f"the component.")
        raise StructureError(
            f"{self.what}: over-determined: the equation from {eq.origin} ({text} = 0) is implied "
            f"by the others or contradicts them.{by} Typical causes: a rigid loop (gears or stuck "
            f"clutches closing a kinematic loop), two sources fixing the same speed or angle, or "
            f"a connection made twice.")

    # ---- derivative propagation --------------------------------------------------------------
    def propagate_derivatives(self, done):
        new = []
        for vid, did in list(self.der_id.items()):
            if vid in done:
                continue
            r, a, b = self.find(vid)
            if r == vid:
                continue
            done.add(vid)
            if r == -1:
                eq = Equation(self.usym[did], f"derivative of constant {self.name(vid)}", "")
                eq.source = self.const_origin.get(vid)  # what fixes the derivative: what fixes vid
                new.append(eq)
                continue
            terms = self.express(vid)[0] if r == COMBO else [(r, a)]
            for rr, _ in terms:
                if not isinstance(self.uvar[rr], Var):
                    raise StructureError(f"{self.what}: {self.name(vid)} is an alias of a "
                                         f"derivative; its derivative would be a second derivative")
            rate = None
            for rr, aa in terms:
                t = aa * self.usym[self._add_der(rr)]
                rate = t if rate is None else rate + t
            what = " + ".join(self.name(rr) for rr, _ in terms)
            eq = Equation(self.usym[did] - rate, f"derivative of {self.name(vid)} = {what} relation",
                          "")
            self.prefer[id(eq)] = did
            new.append(eq)
        return new

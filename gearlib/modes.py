"""Mode combinations and their reduced DAEs.

A model with friction elements has one DAE per combination of element modes (4^n at most). Each is
derived on first use by adding the elements' mode equations to the flat equations and running the
same reduction (:mod:`gearlib.reduce`); a stuck element's ``Hold`` becomes a rigid constraint and
removes a state. Results are cached per combination.

A sliding element whose slip sign (its slip invariants) reduces to 0 identically in a
combination, with its rate, is pinned by the other constraints: with a
:class:`gearlib.component.Pinned`, its slip invariants are replaced by the Pinned invariant,
evaluated as in the combination with the element rigid (same kinematics, its hold redundant).

Every mode DAE is written in the same symbols:

- ``x``: its own states (a subset of the model's variables),
- ``z``: implicit algebraic unknowns (usually none: linear blocks are solved symbolically),
- ``c = [p; h]``: free parameters ``p`` and the held values ``h`` of all elements,
- ``t`` (time) and ``ts`` (segment time, selects pieces of piecewise inputs).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .aliases import COMBO, AliasState
from .component import Hold
from .errors import StructureError
from .fastcall import FastFunction
from .flatten import FlatSystem, pretty
from .reduce import BlockSolve
from .symbolic import DerMarker, Var, lookup, segment_time, substitute, time as TIME


class ModeDAE:
    """The reduced DAE of one mode combination."""

    def __init__(self, manager: "ModeManager", combo: tuple):
        self.manager = manager
        self.combo = combo
        flat = manager.flat
        eqs = []
        for el, code in zip(flat.mode_elements, combo, strict=True):
            eqs.extend(el.equations[code])
        base, base_pending = manager.base()
        what = f"{flat.model.describe()}" + (f" in mode {manager.describe(combo)}" if combo else "")
        st = base.clone(what)
        red = BlockSolve(st, st.eliminate(eqs + base_pending)).run()
        self.red = red
        self.x = red.x
        self.z = red.z
        self.nx = red.x.numel()
        self.nz = red.z.numel()
        self.state_vars = red.states
        self.state_names = [v.full_name for v in red.states]
        self.z_names = red.z_names
        self.xdot = red.xdot
        self.alg = red.alg
        # values of all model variables (global order)
        self.V = ca.vertcat(*[red.value[v] for v in flat.variables])
        self._var_values = {v.sym.element_hash(): red.value[v] for v in flat.variables}
        # invariants of each element in its current code
        inv, nominal, owner, labels, strict = [], [], [], [], []
        self.pinned = []  # elements whose slip the other constraints pin at zero (Pinned)
        for k, (el, code) in enumerate(zip(flat.mode_elements, combo, strict=True)):
            for expr, iv in self._invariants(k, el.modeset.modes[code]):
                inv.append(expr)
                nominal.append(float(iv.nominal))
                owner.append(k)
                labels.append(iv.label)
                strict.append(bool(iv.strict))
        self.inv_strict = np.array(strict, dtype=bool)
        self.inv = ca.vertcat(*inv) if inv else ca.SX(0, 1)
        self.inv_nominal = np.array(nominal)
        self.inv_owner = owner
        self.inv_labels = labels
        self.energy = ca.vertcat(self.to_mode(flat.stored_energy),
                                 self.to_mode(flat.supplied_power),
                                 self.to_mode(flat.dissipated_power))
        self._fns = {}
        self._checked = {}  # parameter values (bytes) -> error message or None

    def _invariants(self, k, mode):
        """``(expression in this combination, Invariant)`` of element ``k`` in ``mode``: its
        invariants; where the mode has a :class:`gearlib.component.Pinned` and each of its slip
        invariants (a slip's sign, ``Invariant.slip``) is identically 0 here, with its rate, the
        element's slip is pinned: those are replaced by the Pinned invariant, evaluated as in the
        combination with the element rigid (:meth:`_as_rigid`)."""
        own = [(self.to_mode(iv.expr), iv) for iv in mode.invariants]
        pin = mode.pinned
        slips = [e for e, iv in own if iv.slip]
        if pin is None or not slips or not all(self._identically_zero(e) for e in slips):
            return own
        self.pinned.append(k)
        return [(e, iv) for e, iv in own if not iv.slip] + \
            [(self._as_rigid(k, pin.rigid, pin.invariant.expr), pin.invariant)]

    def _identically_zero(self, e):
        """Whether ``e`` is 0 whatever the state, the unknowns and the time (so is its rate)."""
        moving = ca.vertcat(self.x, self.z, TIME, segment_time)
        return not ca.depends_on(e, moving) and ca.simplify(e).is_zero()

    def _as_rigid(self, k, code, expr):
        """``expr`` (a model expression) as in the combination with element ``k`` in its rigid
        mode ``code``, written in this combination's symbols, where ``k``'s slip is pinned.

        The two combinations have the same kinematics: that one's states take their values
        here, and ``k``'s held value is its held expression here (a constant); the rigid
        element's hold is redundant there, so its reaction is a torque internal to the loop that
        pins it, and the accelerations are the same too. A value that needs that combination's
        implicit unknowns, or a combination with other states, is an error
        (:class:`StructureError`)."""
        m = self.manager
        el = m.elements[k]
        other = m.dae(self.combo[:k] + (code,) + self.combo[k + 1:])
        e = other.to_mode(expr)
        why = None
        if other.nx != self.nx:
            why = f"that combination has {other.nx} states and this one {self.nx}"
        elif other.nz and ca.depends_on(e, other.z):
            why = (f"what it would carry there depends on that combination's implicit unknowns "
                   f"{', '.join(other.z_names[:4])}")
        if why:
            raise StructureError(
                f"{el.component.describe()}: its slip is pinned at zero in {m.describe(self.combo)}, "
                f"and its pinned invariant is evaluated as in its {el.modeset.modes[code].name} "
                f"mode, but {why}: that needs the same states there and an explicit value")
        src = [v.sym for v in other.state_vars] + list(el.holds.values())
        dst = [self.to_mode(v) for v in src[:other.nx]] + \
            [self.to_mode(el.hold_exprs[label]) for label in el.holds]
        self.red.assumed_zero = self.red.assumed_zero + other.red.assumed_zero
        self.red.divisors = self.red.divisors + other.red.divisors
        return substitute(e, ca.vertcat(*src), ca.vertcat(*dst))

    def check_parameters(self, c):
        """The parameter values ``c`` (with held values) against the decisions the reduction
        took from the build-time values: coefficients taken as 0 must still be 0, and
        coefficients divided by must not be 0. Returns an error message or None."""
        red = self.red
        if not red.assumed_zero and not red.divisors:
            return None
        key = np.asarray(c, dtype=float).tobytes()
        if key in self._checked:
            return self._checked[key]
        fn = self._fns.get("assumptions")
        if fn is None:
            z = [e for e, *_ in red.assumed_zero] or [ca.SX(0)]
            dv = [e for e, *_ in red.divisors] or [ca.SX(1)]
            fn = ca.Function("assumptions", [self.manager.c], [ca.vertcat(*z), ca.vertcat(*dv)])
            self._fns["assumptions"] = fn
        zv, dv = (np.array(o).ravel() for o in fn(c))
        names = self.manager.flat.names
        msg = None
        for (e, origin, text), v in zip(red.assumed_zero, zv, strict=False):
            if v != 0:
                msg = (f"{origin}: the coefficient {pretty(e, names)} was 0 when the model was "
                       f"built, so the term it multiplies in {text} = 0 was left out of the "
                       f"reduced equations; with the parameters of this run it is {v:.6g}. Build "
                       f"a new Simulator with these parameter values (set them on the model) "
                       f"instead of overriding them")
                break
        if msg is None:
            for (e, origin, text, unknown), v in zip(red.divisors, dv, strict=False):
                if not (np.isfinite(v) and v != 0):
                    msg = (f"{origin}: {text} = 0 is solved for {unknown} by dividing by "
                           f"{pretty(e, names)}, which is {0.0 if v == 0 else v:g} with the "
                           f"parameters of this run; check those parameters, or build a new "
                           f"Simulator with these values (set them on the model) so that the "
                           f"equations are reduced for them")
                    break
        self._checked[key] = msg
        return msg

    def to_mode(self, expr):
        """Express a model expression (variables, their derivatives, parameters) in this mode."""
        expr = ca.SX(expr)
        syms = ca.symvar(expr)
        if not syms:
            return expr
        src, dst = [], []
        for s in syms:
            h = s.element_hash()
            if h in self._var_values:
                src.append(s)
                dst.append(self._var_values[h])
                continue
            entry = lookup(s)
            if isinstance(entry, DerMarker):
                val = self.red.der_value.get(entry.var)
                if val is None:
                    val = self.time_derivative(self._var_values[entry.var.sym.element_hash()])
                src.append(s)
                dst.append(val)
        if not src:
            return expr
        return substitute(expr, ca.vertcat(*src), ca.vertcat(*dst))

    # ---- CasADi functions (built on first use) ---------------------------------------------
    def args(self):
        m = self.manager
        return [self.x, self.z, m.c, TIME, segment_time]

    def fn(self, key):
        f = self._fns.get(key)
        if f is None:
            f = self._build(key)
            self._fns[key] = f
        return f

    def _build(self, key):
        a = self.args()
        names = ["x", "z", "c", "t", "ts"]
        d = ca.densify
        if key == "ode":
            return ca.Function("ode", a, [d(self.xdot), d(self.alg)], names, ["xdot", "alg"])
        if key == "outputs":
            return ca.Function("outputs", a, [d(self.V)], names, ["V"])
        if isinstance(key, tuple) and key[0] == "outputs":  # a subset of the variables
            return ca.Function("outputs_of", a, [d(self.V[list(key[1])])], names, ["V"])
        if key == "inv":
            g = self.inv
            gdot = self.time_derivative(g)
            return ca.Function("inv", a, [d(g), d(gdot)], names, ["g", "gdot"])
        if key == "inv_jac":
            return ca.Function("inv_jac", a, [d(ca.jacobian(self.inv, ca.vertcat(self.x, self.z)))],
                               names, ["g_xz"])
        if key == "inv_marginal":  # only at switching instants where dg/dt is zero to round-off
            gdot = self.time_derivative(self.inv)
            return ca.Function("inv_marginal", a, [d(self.time_derivative(gdot)),
                                                   d(ca.jacobian(gdot, ca.vertcat(self.x, self.z)))],
                               names, ["gddot", "gdot_xz"])
        if key == "energy":
            return ca.Function("energy", a, [d(self.energy)], names, ["e"])
        if key == "zsolve":
            return self._zsolver()
        if key == "hold_rate":
            ex = [self.to_mode(el.hold_exprs[label]) for el in self.manager.elements
                  for label in el.holds]
            rate = self.time_derivative(ca.vertcat(*ex)) if ex else ca.SX(0, 1)
            return ca.Function("hold_rate", a, [d(rate)], names, ["rate"])
        raise KeyError(key)

    def time_derivative(self, expr):
        """d/dt of an expression of (x, z, c, t) along this mode's solution."""
        expr = ca.SX(expr)
        d = ca.jacobian(expr, TIME) + ca.mtimes(ca.jacobian(expr, self.x), self.xdot)
        if self.nz:
            gz = ca.jacobian(self.alg, self.z)
            rhs = ca.mtimes(ca.jacobian(self.alg, self.x), self.xdot) + ca.jacobian(self.alg, TIME)
            zdot = -ca.solve(gz, rhs)
            d = d + ca.mtimes(ca.jacobian(expr, self.z), zdot)
        return d

    def _zsolver(self):
        """Residual and Jacobian of the algebraic equations, for :meth:`consistent_z`.

        (Not CasADi's 'newton' rootfinder: with its line search it never returns when the
        Jacobian has underflowed to zero while the residual stays away from zero, e.g. the slip
        speed of a Stribeck clutch against a massless spring that has no solution.)"""
        if not self.nz:
            return None
        m = self.manager
        other = ca.vertcat(self.x, m.c, TIME, segment_time)
        return ca.Function("g_gz", [self.z, other],
                           [ca.densify(self.alg), ca.densify(ca.jacobian(self.alg, self.z))])

    # ---- numeric helpers --------------------------------------------------------------------
    def consistent_z(self, x, c, t, ts, z_guess, abstol=1e-12, max_iter=50):
        """Solve the algebraic equations for ``z`` from ``z_guess`` (damped Newton, at most
        ``max_iter`` iterations). Returns the best iterate found; the caller checks what it
        implies (non-finite or failing invariants), as an unsolvable system has no root."""
        if not self.nz:
            return np.zeros(0)
        f = self.fn("zsolve")
        other = np.concatenate([x, c, [t, ts]])
        z = np.array(z_guess, dtype=float).ravel()

        def resid(zz):
            g, J = f(zz, other)
            return np.array(g).ravel(), np.array(J)

        g, J = resid(z)
        norm = np.max(np.abs(g)) if g.size else 0.0
        for _ in range(max_iter):
            if not np.isfinite(norm) or norm <= abstol:
                break
            try:
                dz = np.linalg.solve(J, -g)
            except np.linalg.LinAlgError:
                dz = np.linalg.lstsq(J, -g, rcond=None)[0]
            if not np.all(np.isfinite(dz)) or not np.any(dz):
                break
            step, improved = 1.0, False
            for _ in range(30):  # backtracking on the residual norm
                zt = z + step * dz
                gt, Jt = resid(zt)
                nt = np.max(np.abs(gt))
                if np.isfinite(nt) and nt < norm:
                    improved = True
                    break
                step *= 0.5
            if not improved:
                break  # no descent along the Newton direction: no root nearby
            converged = np.all(np.abs(zt - z) <= 1e-15 * (1.0 + np.abs(z)))
            z, g, J, norm = zt, gt, Jt, nt
            if converged:
                break
        return z

    def state_from_values(self, V):
        """This mode's state vector from values of all model variables (global order)."""
        return V[self.manager.index_of_states(self)]

    def z_guess_from_values(self, V):
        return self.manager.z_guess(self, V)


class ModeManager:
    """Owns the flat system, the constant vector ``c`` and the cache of mode DAEs."""

    def __init__(self, flat: FlatSystem):
        self.flat = flat
        self.elements = flat.mode_elements
        hold_syms, hold_names = [], []
        for el in self.elements:
            for label, d in el.holds.items():
                hold_syms.append(d)
                hold_names.append(f"{el.name}.{label}")
        self.hold_names = hold_names
        self.nh = len(hold_syms)
        self.np = flat.p.numel()
        self.c = ca.vertcat(flat.p, *hold_syms) if hold_syms else flat.p
        pv, _ = flat.parameter_values()
        self.c_nominal = np.concatenate([pv, np.zeros(self.nh)])
        self.var_syms = ca.vertcat(*[v.sym for v in flat.variables])
        self.var_index = {v.sym.element_hash(): k for k, v in enumerate(flat.variables)}
        self.var_names = [v.full_name for v in flat.variables]
        self._cache = {}
        self._base = None
        self._base_alias = None
        self._state_index = {}
        hold_exprs = []
        for el in self.elements:
            for label in el.holds:
                hold_exprs.append(el.hold_exprs[label])
        # held expressions as functions of all variable values (and parameters)
        self.hold_fn = ca.Function("holds", [self.var_syms, flat.p],
                                   [ca.densify(ca.vertcat(*hold_exprs)) if hold_exprs else ca.SX(0, 1)])
        self._hold_fast = None  # hold_fn's FastFunction (hold_values)
        self.hold_slices = []
        k = 0
        for el in self.elements:
            n = len(el.holds)
            self.hold_slices.append(slice(self.np + k, self.np + k + n))
            k += n
        # per element: which codes hold something rigid, and the scale of its slip speed (the
        # nominal of its slip invariants, e.g. a clutch's w_rel >= 0), for the check that an
        # element only becomes rigid when its held quantity is at rest
        self.holding = [{code for code, mode in el.modeset.modes.items()
                         if any(isinstance(e, Hold) for e in mode.equations)} for el in self.elements]
        self.rate_nominal = []
        for el in self.elements:
            noms = [float(iv.nominal) for mode in el.modeset.modes.values()
                    for iv in mode.invariants if iv.slip]
            self.rate_nominal.append(min(noms) if noms else 1.0)

    def base(self):
        """Alias elimination of the mode-independent equations, done once."""
        if self._base is None:
            flat = self.flat
            st = AliasState(flat.variables, self.c, self.c_nominal, flat.names, flat.model.describe())
            pending = st.eliminate(flat.equations)
            self._base = (st, pending)
        return self._base

    def propagate_start(self, V, fixed, c):
        """Start values with the fixed ones carried through the mode-independent aliases
        (connections, gears): every variable rigidly tied to a fixed one gets the value that
        follows from it; the others keep their start values."""
        if self._base_alias is None:
            st, _ = self.base()
            roots, A, B = [], [], []
            for v in self.flat.variables:
                r, a, b = st.find(st.uid[v.sym.element_hash()])
                if r == COMBO:  # tied to several roots: left as it is (the mode's start solves)
                    roots.append(-2)
                    a, b = 0.0, 0.0
                elif r == -1:
                    roots.append(-1)
                elif isinstance(st.uvar[r], Var):
                    roots.append(self.var_index[st.usym[r].element_hash()])
                else:
                    roots.append(-2)  # tied to a derivative: left as it is
                A.append(a)
                B.append(b)
            fn = ca.Function("base_alias", [self.c], [ca.vertcat(*A), ca.vertcat(*B)])
            self._base_alias = (np.array(roots, dtype=int), fn)
        roots, fn = self._base_alias
        A, B = (np.array(o).ravel() for o in fn(c))
        root_val = {}
        for k in np.nonzero(fixed)[0]:
            r = roots[k]
            if r >= 0 and A[k] != 0 and r not in root_val:
                root_val[r] = (V[k] - B[k]) / A[k]
        out = np.array(V, dtype=float)
        for k in range(len(out)):
            r = roots[k]
            if fixed[k] or r == -2:
                continue
            out[k] = B[k] if r == -1 else A[k] * root_val.get(r, V[r]) + B[k]
        return out

    def combo(self, mode, what="initial_mode", error=None):
        """The combination of mode codes that ``mode`` ({element name: code}, elements left out
        in their first start mode; or a tuple of codes in element order) names. An unknown
        element (with the closest names), a code the element does not have or a tuple of the
        wrong length is an ``error`` (default ModelError) naming ``what``."""
        import difflib
        from .errors import ModelError
        error = error or ModelError
        elements = self.elements
        known = [el.name for el in elements]
        if mode is None:
            mode = {}
        if not isinstance(mode, dict):
            combo = tuple(mode)
            if len(combo) != len(elements):
                raise error(f"{what} {combo} has {len(combo)} codes for {len(elements)} "
                            f"elements with modes")
            mode = dict(zip(known, combo, strict=True))
        unknown = [k for k in mode if k not in known]
        if unknown:
            close = difflib.get_close_matches(str(unknown[0]), known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise error(f"{what}: {', '.join(repr(k) for k in unknown)} "
                        f"{'is not an element' if len(unknown) == 1 else 'are not elements'} "
                        f"with modes{hint}; the elements with modes are "
                        f"{', '.join(repr(k) for k in known) if known else '(none)'}")
        combo = []
        for el in elements:
            code = mode.get(el.name, el.modeset.start_order[0])
            if code not in el.modeset.modes:
                raise error(f"{what}: {el.name} has no mode {code!r}; modes are "
                            f"{list(el.modeset.modes)}")
            combo.append(code)
        return tuple(combo)

    def describe(self, combo):
        if not combo:
            return "(no modes)"
        parts = []
        for el, code in zip(self.elements, combo, strict=True):
            parts.append(f"{el.name}={el.modeset.modes[code].name}")
        return "[" + ", ".join(parts) + "]"

    def dae(self, combo) -> ModeDAE:
        combo = tuple(combo)
        d = self._cache.get(combo)
        if d is None:
            d = ModeDAE(self, combo)
            self._cache[combo] = d
        return d

    @property
    def built(self):
        return dict(self._cache)

    def index_of_states(self, dae: ModeDAE):
        idx = self._state_index.get(dae.combo)
        if idx is None:
            idx = np.array([self.var_index[v.sym.element_hash()] for v in dae.state_vars], dtype=int)
            self._state_index[dae.combo] = idx
        return idx

    def z_guess(self, dae: ModeDAE, V):
        out = []
        for s in ca.vertsplit(dae.z):
            k = self.var_index.get(s.element_hash())
            out.append(V[k] if k is not None else 0.0)
        return np.array(out)

    def hold_values(self, V, p):
        """The held expressions at the variable values ``V`` and parameter values ``p``."""
        if self._hold_fast is None:
            self._hold_fast = FastFunction(self.hold_fn)
        return np.array(self._hold_fast(V, p)[0]).ravel()

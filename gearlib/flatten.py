"""Flattening: from a component tree to one flat set of equations.

``FlatSystem(model)`` walks the tree and collects variables, parameters (free and bound),
equations (each tagged with the component it came from), connection equations (Modelica
semantics, including inside/outside connectors of composite components), mode declarations,
time events and the energy bookkeeping. It knows nothing of particular components.

The reduction of a flat system for one mode combination, the general linear alias pass, lives
in :mod:`gearlib.reduce`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import math

import casadi as ca

from . import parameter_use
from .checks import check_massless_friction, check_references
from .component import Component, Hold, ModeSet, Periodic
from .connectors import Connector, SupportConnector, TransSupportConnector, coupling_hint
from .errors import ConnectorError, ModelError, ParameterError, did_you_mean
from .symbolic import Var, residual, substitute


@dataclass
class Equation:
    res: ca.SX  # residual, = 0
    origin: str  # component (or connection set) it comes from
    text: str = ""  # how it was written, for messages
    # a Hold's equation: (held symbol, reaction, capacity), reaction and capacity may be None
    hold: tuple | None = None

    def describe(self):
        return f"{self.origin}: {self.text}" if self.text else self.origin


@dataclass
class ModeElement:
    """A component with discrete modes, as the flattener sees it."""
    index: int
    name: str  # full component name
    component: Component
    modeset: ModeSet
    holds: dict = field(default_factory=dict)  # label -> discrete SX symbol
    # per code: list of Equation (holds already turned into residuals expr - d)
    equations: dict = field(default_factory=dict)
    hold_exprs: dict = field(default_factory=dict)  # label -> expression held

    @property
    def codes(self):
        return list(self.modeset.modes)


def _check_nominal(comp, mode, inv, validate):
    """An invariant's ``nominal`` (its size, for the event tolerances) must be a finite
    positive number, fixed when the model is built. A bad one that comes from a bad parameter
    value (NaN) is reported as that parameter's error (``validate()`` raises it)."""
    try:
        v = float(inv.nominal)
    except (TypeError, ValueError, RuntimeError):  # a symbolic expression (casadi raises)
        v = None
    if v is None or not math.isfinite(v) or v <= 0:
        validate()
        raise ModelError(
            f"{comp.describe()}: the invariant {inv.label!r} of mode {mode.name!r} has nominal "
            f"{inv.nominal!r}; it must be a finite positive number (the size of the invariant's "
            f"expression in normal operation, for the event tolerances). Give a number, e.g. "
            f"a parameter's numeric value rather than its symbol")
    inv.nominal = v


def pretty(expr, names):
    """Render an SX expression with full variable names (``names``: hash -> name)."""
    expr = ca.SX(expr)
    syms = ca.symvar(expr)
    if not syms:
        return str(expr)
    repl = [ca.SX.sym(names.get(s.element_hash(), s.name())) for s in syms]
    return str(substitute(expr, ca.vertcat(*syms), ca.vertcat(*repl)))


class FlatSystem:
    """All equations of a model, flattened (see module docstring)."""

    def __init__(self, model: Component):
        if not isinstance(model, Component):
            raise ModelError(f"expected a Model or Component, got {model!r}")
        self.model = model
        self.variables: list[Var] = []
        self.equations: list[Equation] = []
        self.mode_elements: list[ModeElement] = []
        self.time_events = []  # SX expressions of parameters
        self.periodic_events = []  # (first, period, who): events first + k period
        self.names = {}  # symbol hash -> full name (variables, der symbols, parameters)
        self._collect()
        self._connections()
        check_references(self)
        self.massless_notes = check_massless_friction(self)  # [(element, message)]
        self._parameters()
        self._substitute_bound()
        for el in self.mode_elements:
            for mode in el.modeset.modes.values():
                for inv in mode.invariants + ([mode.pinned.invariant] if mode.pinned else []):
                    _check_nominal(el.component, mode, inv, self.parameter_values)

    # ------------------------------------------------------------------------------------------
    def _collect(self):
        stored, dissipated, supplied = [], [], []
        self.components = list(self.model.walk())
        for comp in self.components:
            for v in comp._vars.values():
                self._add_var(v)
            for port in comp._ports.values():
                for v in port._vars.values():
                    self._add_var(v)
        for comp in self.components:
            try:
                eqs = list(comp.equations()) + list(comp._equations)
            except ModelError:
                raise
            except Exception as exc:  # an error in a component's own equation code
                raise ModelError(f"{comp.describe()}: building its equations failed: {exc}") from exc
            for k, eq in enumerate(eqs):
                try:
                    r = residual(eq)
                except ModelError as exc:
                    raise ModelError(f"{comp.describe()}: equation {k + 1}: {exc}") from None
                self.equations.append(Equation(r, comp.describe(), _eq_text(eq)))
            ms = comp.modes()
            if ms is not None:
                self._add_mode_element(comp, ms)
            for te in comp.time_events():
                if isinstance(te, Periodic):
                    self.periodic_events.append((te.first, te.period, comp.describe()))
                else:
                    self.time_events.append((ca.SX(te), comp.describe()))
            stored.append(ca.SX(comp.stored_energy()))
            dissipated.append(ca.SX(comp.dissipated_power()))
            supplied.append(ca.SX(comp.supplied_power()))
        self.stored_energy = ca.sum1(ca.vertcat(*stored)) if stored else ca.SX(0)
        self.dissipated_power = ca.sum1(ca.vertcat(*dissipated)) if dissipated else ca.SX(0)
        self.supplied_power = ca.sum1(ca.vertcat(*supplied)) if supplied else ca.SX(0)

    def _add_var(self, v: Var):
        self.variables.append(v)
        self.names[v.sym.element_hash()] = v.full_name
        self.names[v.der_sym.element_hash()] = f"der({v.full_name})"

    def _add_mode_element(self, comp, ms: ModeSet):
        if not isinstance(ms, ModeSet):
            raise ModelError(f"{comp.describe()}: modes() must return a ModeSet")
        el = ModeElement(len(self.mode_elements), comp.full_name, comp, ms)
        for code, mode in ms.modes.items():
            eqs = []
            for eq in mode.equations:
                if isinstance(eq, Hold):
                    if eq.label not in el.holds:
                        d = ca.SX.sym(f"{comp.full_name}.{eq.label}")
                        el.holds[eq.label] = d
                        el.hold_exprs[eq.label] = eq.expr
                        self.names[d.element_hash()] = f"{comp.full_name}.{eq.label}"
                    eqs.append(Equation(eq.expr - el.holds[eq.label],
                                        f"{comp.describe()} in mode {mode.name}",
                                        f"{eq.label}: held constant",
                                        (el.holds[eq.label], eq.reaction, eq.capacity)))
                else:
                    eqs.append(Equation(residual(eq), f"{comp.describe()} in mode {mode.name}",
                                        _eq_text(eq)))
            el.equations[code] = eqs
            self._check_pinned(comp, ms, mode)
        self.mode_elements.append(el)

    @staticmethod
    def _check_pinned(comp, ms: ModeSet, mode):
        """A mode's :class:`Pinned` names a rigid mode of the same element (one with a Hold)."""
        pin = mode.pinned
        if pin is None:
            return
        rigid = ms.modes.get(pin.rigid)
        if rigid is None or not any(isinstance(e, Hold) for e in rigid.equations):
            what = "is not one of its modes" if rigid is None else f"({rigid.name}) holds nothing"
            raise ModelError(f"{comp.describe()}: mode {mode.name!r} is pinned to mode "
                             f"{pin.rigid!r}, which {what}; Pinned(rigid=) names the mode with "
                             f"the Hold (modes: {list(ms.modes)})")

    # ------------------------------------------------------------------------------------------
    def _connections(self):
        """Connection-set equations with inside/outside connectors (Modelica semantics)."""
        parent = {}

        def find(k):
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        ports = {}  # element key -> (connector, role)
        for comp in self.components:
            for a, b in comp._connections:
                keys = []
                for p in (a, b):
                    if not _is_under(p.owner, comp):
                        raise ConnectorError(
                            f"{comp.describe()}: connect({a.full_name}, {b.full_name}): "
                            f"{p.full_name} is not a port of {comp.describe()} or of its children")
                    role = "outside" if p.owner is comp else "inside"
                    key = (id(p), role)
                    ports[key] = (p, role)
                    parent.setdefault(key, key)
                    keys.append(key)
                if a is b:
                    raise ConnectorError(f"{comp.describe()}: {a.full_name} is connected to itself")
                self._check_compatible(comp, a, b)
                ra, rb = find(keys[0]), find(keys[1])
                if ra != rb:
                    parent[ra] = rb
        sets = {}
        for key in ports:
            sets.setdefault(find(key), []).append(ports[key])
        inside_connected = set()
        for members in sets.values():
            self._set_equations(members)
            for p, role in members:
                if role == "inside":
                    inside_connected.add(id(p))
        # unconnected connectors: zero flow; required ports and signal inputs must be connected
        for comp in self.components:
            for port in comp._ports.values():
                if id(port) in inside_connected:
                    continue
                is_root_port = comp is self.model
                desc = f" ({port.spec.description})" if port.spec.description else ""
                if port.is_signal:
                    if port.direction == "input" and not is_root_port:
                        raise ConnectorError(f"signal input {port.full_name!r}{desc} is not "
                                             f"connected; connect it to a signal source (e.g. a "
                                             f"Constant block)")
                    continue
                if port.spec.required and not is_root_port:
                    raise ConnectorError(f"{port.describe()}{desc} must be connected: "
                                         f"{_required_hint(comp, port)}")
                for fname, _, _ in port.flows:
                    v = port.var(fname)
                    self.equations.append(Equation(v.sym, port.describe(), "unconnected: zero flow"))

    def _check_compatible(self, comp, a: Connector, b: Connector):
        if a.domain != b.domain:
            raise ConnectorError(f"{comp.describe()}: cannot connect {a.describe()} "
                                 f"({a.domain}) to {b.describe()} ({b.domain}); connect only "
                                 f"ports of the same domain "
                                 f"({coupling_hint(a.domain, b.domain)})")

    def _set_equations(self, members):
        first, _ = members[0]
        where = "connection set {" + ", ".join(p.full_name for p, _ in members) + "}"
        if first.is_signal:
            sources = [p for p, role in members if (p.direction == "output") == (role == "inside")]
            sinks = [p for p, role in members if (p.direction == "output") != (role == "inside")]
            if len(sources) > 1:
                raise ConnectorError(f"{where}: more than one signal drives it "
                                     f"({', '.join(p.full_name for p in sources)}); an input "
                                     f"takes exactly one source: remove all but one of these "
                                     f"connections, or combine the signals with an Add block")
            if not sources:
                if all(p.owner is self.model for p in sinks):
                    return
                raise ConnectorError(f"{where}: signal input(s) "
                                     f"{', '.join(p.full_name for p in sinks)} have no source; "
                                     f"connect a signal output (e.g. a Constant block) to them")
            src = sources[0].var("").sym
            for p in sinks:
                self.equations.append(Equation(p.var("").sym - src, where, "signal"))
            return
        for vname, _, _ in first.potentials:
            s0 = first.var(vname).sym
            for p, _ in members[1:]:
                self.equations.append(Equation(p.var(vname).sym - s0, where, f"equal {vname}"))
        for fname, _, _ in first.flows:
            total = 0
            for p, role in members:
                total = total + (p.var(fname).sym if role == "inside" else -p.var(fname).sym)
            self.equations.append(Equation(ca.SX(total), where, f"sum of {fname} = 0"))

    # ------------------------------------------------------------------------------------------
    def _parameters(self):
        """Free parameters (numbers, settable by name) and bound ones (expressions of others)."""
        self.free = []  # (name, sym, value or None, Param)
        self.bound = []  # (name, sym, expr, Param)
        self.param_index = {}
        for comp in self.components:
            for p in comp._params.values():
                for name, sym, value in p.scalars():
                    self.names[sym.element_hash()] = name
                    if isinstance(value, ca.SX):
                        self.bound.append((name, sym, value, p))
                    else:
                        self.param_index[name] = len(self.free)
                        self.free.append((name, sym, value, p))
        self.p = ca.vertcat(*[e[1] for e in self.free]) if self.free else ca.SX(0, 1)

    def _substitute_bound(self):
        if not self.bound:
            self.bound_values = {}
            return
        syms = ca.vertcat(*[b[1] for b in self.bound])
        exprs = ca.vertcat(*[b[2] for b in self.bound])
        free_hashes = {e[1].element_hash() for e in self.free}
        bound_hashes = {b[1].element_hash() for b in self.bound}
        for _ in range(len(self.bound) + 1):
            if not ca.depends_on(exprs, syms):
                break
            exprs = substitute(exprs, syms, exprs)
        else:
            raise ParameterError("parameters are bound to each other in a cycle: "
                                 + ", ".join(b[0] for b in self.bound))
        for k, (name, _, _, _) in enumerate(self.bound):
            for s in ca.symvar(exprs[k]):
                h = s.element_hash()
                if h not in free_hashes and h not in bound_hashes:
                    raise ParameterError(f"parameter {name} is bound to an expression containing "
                                         f"{s.name()!r}, which is not a parameter of the model")
        self.bound_exprs = exprs
        self.bound_syms = syms

        def sub(x):
            return substitute(x, syms, exprs)

        for eq in self.equations:
            eq.res = sub(eq.res)
        for el in self.mode_elements:
            for eqs in el.equations.values():
                for eq in eqs:
                    eq.res = sub(eq.res)
                    if eq.hold is not None and eq.hold[1] is not None:
                        eq.hold = (eq.hold[0], sub(eq.hold[1]), sub(eq.hold[2]))
            for mode in el.modeset.modes.values():
                for inv in mode.invariants + ([mode.pinned.invariant] if mode.pinned else []):
                    inv.expr = sub(inv.expr)
            el.hold_exprs = {k: sub(v) for k, v in el.hold_exprs.items()}
        self.time_events = [(sub(te), who) for te, who in self.time_events]
        self.periodic_events = [(sub(a), sub(b), who) for a, b, who in self.periodic_events]
        self.stored_energy = sub(self.stored_energy)
        self.dissipated_power = sub(self.dissipated_power)
        self.supplied_power = sub(self.supplied_power)
        self._bound_sub = sub

    def substitute_bound(self, expr):
        """Replace bound parameters in ``expr`` by expressions of the free ones."""
        if not self.bound:
            return ca.SX(expr)
        return self._bound_sub(ca.SX(expr))

    # ------------------------------------------------------------------------------------------
    def parameter_values(self, overrides=None):
        """Numeric values of the free parameters, with ``overrides`` ({name: value}) applied and
        every value (including the bound ones, evaluated) validated."""
        import numpy as np
        values = [0.0 if v is None else float(v) for _, _, v, _ in self.free]
        given = [v is not None for _, _, v, _ in self.free]
        unused = None  # a set parameter nothing uses: refused after the components' own checks
        for (pname, _, v, par) in self.free:
            if v is not None and pname not in (overrides or {}):
                par.spec.validate(f"parameter {pname} ({par.owner.describe()})", v)
        for name, value in (overrides or {}).items():
            if name not in self.param_index:
                if any(b[0] == name for b in self.bound):
                    raise ParameterError(f"parameter {name!r} is computed from other parameters "
                                         f"and cannot be set; set the ones it depends on")
                raise ParameterError(f"unknown parameter {name!r}" + did_you_mean(name, self.param_index))
            i = self.param_index[name]
            pname, _, default, par = self.free[i]
            why = par.owner.unused_parameters().get(par.name)
            if why:
                raise ParameterError(f"parameter {pname} ({par.owner.describe()}) does not take "
                                     f"effect: {why}")
            if not unused and (default is None or float(value) != float(default)) and \
                    self.unused_reason(pname):  # (its own value again changes nothing either)
                unused = (pname, par)
            par.spec.validate(f"parameter {pname} ({par.owner.describe()})", value)
            values[i] = float(value)
            given[i] = True
        pv = np.array(values, dtype=float)
        if self.bound:
            f = ca.Function("bound", [self.p], [self.bound_exprs])
            bv = np.array(f(pv)).ravel()
            for k, (name, _, _, par) in enumerate(self.bound):
                par.spec.validate(lambda k=k, name=name, par=par: (
                    f"parameter {name} ({par.owner.describe()}, computed from "
                    f"{parameter_use.sources_of_bound(self, k)})"), float(bv[k]))
        else:
            bv = []
        self._check_values(pv, given, bv)
        if unused:
            pname, par = unused
            raise ParameterError(f"parameter {pname} ({par.owner.describe()}) does not take "
                                 f"effect: {self.unused_reason(pname)}")
        return pv, given

    def _check_values(self, pv, given, bv):
        """Cross-parameter checks of components (``Component.check_values``) on the values of
        this run, so that an override cannot break a rule checked at construction."""
        checkers = [c for c in self.components
                    if type(c).check_values is not Component.check_values]
        if not checkers:
            return
        num = {name: (float(pv[i]) if given[i] else None)
               for i, (name, _, _, _) in enumerate(self.free)}
        num.update({name: float(bv[k]) for k, (name, _, _, _) in enumerate(self.bound)})
        for comp in checkers:
            try:
                comp.check_values(parameter_use.numeric_values(comp, num))
            except ParameterError as exc:
                sources = parameter_use.sources_of_component(self, comp)
                if not sources:
                    raise
                raise ParameterError(f"{exc} (its parameters are computed from "
                                     f"{', '.join(sources)}: set those to valid values)") from None

    def unused_free_parameters(self):
        """The free parameters nothing of the model uses (:func:`gearlib.parameter_use.unused`):
        every derivative with respect to one is 0, and setting one would change nothing."""
        if "_unused" not in self.__dict__:
            self._unused = parameter_use.unused(self)
        return list(self._unused)

    def unused_reason(self, name):
        """Why setting the free parameter ``name`` would change nothing, or ""."""
        if name not in self.unused_free_parameters():
            return ""
        return ("no equation, invariant, time event or start value of the model uses it (a "
                "start value or an option that was not given when the component was built is "
                "not part of the model: give it when building the component)")


def _required_hint(comp, port):
    """What to do about a required port left open."""
    is_support = isinstance(port, (SupportConnector, TransSupportConnector))
    hint = ("connect it to the housing it reacts against (e.g. a Fixed)"
            if is_support else "connect it")
    cond = getattr(port.spec, "condition", None)
    if isinstance(cond, str):
        hint += f", or build {comp.describe()} with {cond}=False"
    return hint


def _is_under(owner, comp):
    c = owner
    while c is not None:
        if c is comp:
            return True
        c = c._parent if isinstance(c, Component) else getattr(c, "owner", None)
    return False


def _eq_text(eq):
    try:
        return str(eq)
    except Exception:
        return ""

"""Symbols of the modelling language: variables, parameters, time and ``der``.

Every variable and parameter is a scalar CasADi ``SX`` symbol with a name, a unit and a
description. Components declare them as class attributes (``Variable(...)``, ``Parameter(...)``);
each component instance gets its own symbols. Equations are written with ``==`` between SX
expressions and turned into residuals ``lhs - rhs``.
"""
from __future__ import annotations

import math
import numbers
import weakref

import casadi as ca

from .errors import ModelError, ParameterError
from . import units as _units

#: Model time t [s].
time = ca.SX.sym("time")
#: A time inside the current integration segment. Piecewise-in-time functions choose their piece
#: with it (so a piece never changes inside a segment) and evaluate the piece with ``time``; the
#: simulator starts a new segment at every breakpoint a component declares (see ``time_events``).
segment_time = ca.SX.sym("segment_time")

REQUIRED = object()

# symbol hash -> Var / Param, to find the declaration behind an SX symbol (for der(), names)
_registry: "weakref.WeakValueDictionary[int, object]" = weakref.WeakValueDictionary()


def lookup(sym):
    """The Var or Param behind a scalar SX symbol, or None."""
    try:
        return _registry.get(sym.element_hash())
    except Exception:
        return None


class VariableSpec:
    """Class-level declaration of a continuous variable.

    ``start`` is a number or the name of a parameter of the same component; in the latter case
    the start value is *fixed* (an initial condition) whenever that parameter is given (not None).
    ``state`` > 0 prefers the variable as a state when aliases are merged (as Modelica's
    ``stateSelect.prefer``). ``condition`` (the name of an Option) declares a conditional
    variable, which exists only where that option is true (like a conditional port).
    """

    def __init__(self, unit="1", description="", *, start=0.0, state=0, nominal=1.0,
                 condition=None):
        self.unit = unit
        self.description = description
        self.start = start
        self.state = state
        self.nominal = nominal
        self.condition = condition
        self.name = None  # set by __set_name__

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        var = obj._vars.get(self.name)
        if var is None:
            raise ModelError(f"{obj.describe()} has no variable {self.name!r}: it exists only "
                             f"with {self.condition}=True")
        return var.sym


Variable = VariableSpec


class Var:
    """A variable of one component instance."""

    __slots__ = ("name", "owner", "spec", "sym", "_der", "_der_marker", "__weakref__")

    def __init__(self, name, owner, spec: VariableSpec):
        self.name = name
        self.owner = owner
        self.spec = spec
        self.sym = ca.SX.sym(name)
        self._der = None
        self._der_marker = None
        _registry[self.sym.element_hash()] = self

    @property
    def full_name(self):
        return _join(self.owner.full_name if self.owner is not None else "", self.name)

    @property
    def der_sym(self):
        if self._der is None:
            self._der = ca.SX.sym("der(" + self.name + ")")
            self._der_marker = DerMarker(self)  # the registry holds it weakly
            _registry[self._der.element_hash()] = self._der_marker
        return self._der

    def __repr__(self):
        return f"Var({self.full_name} [{self.spec.unit}])"


class DerMarker:
    """Registry entry for the symbol of ``der(var)``."""

    __slots__ = ("var", "__weakref__")

    def __init__(self, var):
        self.var = var

    @property
    def full_name(self):
        return "der(" + self.var.full_name + ")"


def _join(a, b):
    if not b:
        return a
    return f"{a}.{b}" if a else b


class ParameterSpec:
    """Class-level declaration of a parameter.

    ``default`` may be ``REQUIRED`` (the user must give it), ``None`` (optional; the parameter then
    counts as not given) or a number. ``positive``/``nonnegative``/``nonzero`` and ``check`` (a
    callable returning an error text or None) validate the numeric value. ``size`` declares a
    vector parameter (a list of values, scalar symbols ``name[i]``).
    """

    def __init__(self, default=REQUIRED, unit="1", description="", *, positive=False,
                 nonnegative=False, nonzero=False, check=None, size=None, integer=False):
        self.default = default
        self.unit = unit
        self.description = description
        self.positive = positive
        self.nonnegative = nonnegative
        self.nonzero = nonzero
        self.check = check
        self.size = size
        self.integer = integer
        self.name = None

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return obj._params[self.name].sym

    def validate(self, where, value: float):
        """Raise ParameterError if the numeric ``value`` violates this declaration; ``where``
        names the parameter in the message (a string, or a function that makes it, called
        only for a message)."""
        def name():
            return where() if callable(where) else where
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ParameterError(f"{name()} must be a real number, got {value!r}")
        v = float(value)
        if math.isnan(v) or math.isinf(v):
            raise ParameterError(f"{name()} = {v} is not finite")
        if self.positive and not v > 0:
            raise ParameterError(f"{name()} = {v:g} [{self.unit}] must be > 0")
        if self.nonnegative and not v >= 0:
            raise ParameterError(f"{name()} = {v:g} [{self.unit}] must be >= 0")
        if self.nonzero and v == 0:
            raise ParameterError(f"{name()} must not be zero")
        if self.integer and v != round(v):
            raise ParameterError(f"{name()} = {v:g} must be an integer")
        if self.check is not None:
            msg = self.check(v)
            if msg:
                raise ParameterError(f"{name()} = {v:g} [{self.unit}]: {msg}")


Parameter = ParameterSpec


class Param:
    """A parameter of one component instance (scalar, or a vector of scalar symbols).

    ``value`` is a float (a free parameter, settable by name), an SX expression of other
    parameters (bound: follows them), or None (optional and not given).
    """

    __slots__ = ("name", "owner", "spec", "sym", "value", "syms", "__weakref__")

    def __init__(self, name, owner, spec: ParameterSpec, value):
        self.name = name
        self.owner = owner
        self.spec = spec
        where = f"{owner.describe()}: parameter {name}"
        if spec.size is not None or isinstance(value, (list, tuple)):
            vals = list(value) if value is not None else []
            if spec.size is not None and len(vals) != spec.size:
                raise ParameterError(f"{where} needs {spec.size} values, got {len(vals)}")
            self.value = [_convert_value(where + f"[{i}]", spec, v) for i, v in enumerate(vals)]
            self.syms = [ca.SX.sym(f"{name}[{i}]") for i in range(len(vals))]
            self.sym = ca.vertcat(*self.syms) if self.syms else ca.SX(0, 1)
        else:
            self.value = _convert_value(where, spec, value)
            self.syms = [ca.SX.sym(name)]
            self.sym = self.syms[0]
        for s in self.syms:
            _registry[s.element_hash()] = self

    @property
    def full_name(self):
        return _join(self.owner.full_name if self.owner is not None else "", self.name)

    @property
    def given(self):
        return self.value is not None

    def scalars(self):
        """(full name, symbol, value) of each scalar of this parameter."""
        if isinstance(self.value, list):
            return [(f"{self.full_name}[{i}]", s, v)
                    for i, (s, v) in enumerate(zip(self.syms, self.value, strict=True))]
        return [(self.full_name, self.sym, self.value)]


class OptionSpec:
    """Class-level declaration of a structural option: a Python value fixed when the component is
    built (a flag such as ``use_support``, a friction law, a table), not a symbolic parameter."""

    def __init__(self, default=REQUIRED, description="", *, choices=None, check=None):
        self.default = default
        self.description = description
        self.choices = choices
        self.check = check
        self.name = None

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return obj._options[self.name]

    def validate(self, where, value):
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"{where} = {value!r} is not one of {list(self.choices)}")
        if self.check is not None:
            msg = self.check(value)
            if msg:
                raise ParameterError(f"{where} = {value!r}: {msg}")
        return value


Option = OptionSpec


def _convert_value(where, spec, value):
    if value is None:
        return None
    if isinstance(value, _units.Quantity):
        try:
            f_from, d_from = _units.parse(value.unit)
            f_to, d_to = _units.parse(spec.unit)
        except ValueError as exc:
            raise ParameterError(f"{where}: {exc}") from None
        if d_from != d_to:
            raise ParameterError(
                f"{where}: unit {value.unit!r} ({_units.dimension_text(d_from)}) is not compatible "
                f"with the declared unit {spec.unit!r} ({_units.dimension_text(d_to)})")
        value = value.value * f_from / f_to
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        if isinstance(value, ca.DM):
            value = float(value)
        elif value.is_constant():
            value = float(ca.evalf(value))
        else:
            return ca.SX(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{where} must be a number, a Quantity or an expression of other "
                             f"parameters, got {value!r}")
    # range checks happen when the model is flattened, where the full name is known
    return float(value)


def der(expr):
    """Time derivative of a variable or of an expression of variables and ``time``.

    ``der(x)`` of a variable returns the symbol of its derivative; of an expression, the chain rule
    ``sum(d expr/d v * der(v)) + d expr/d time`` (parameters are constant in time).
    """
    expr = ca.SX(expr)
    if expr.numel() != 1:
        raise ModelError(f"der() takes a scalar, got an expression of shape {expr.shape}")
    if expr.is_symbolic():
        entry = lookup(expr)
        if isinstance(entry, Var):
            return entry.der_sym
        if isinstance(entry, Param) or expr.element_hash() == segment_time.element_hash():
            return ca.SX(0)
        if expr.element_hash() == time.element_hash():
            return ca.SX(1)
        raise ModelError(f"der({expr}) : {expr} is not a declared variable")
    if expr.is_constant():
        return ca.SX(0)
    out = ca.jacobian(expr, time) if ca.depends_on(expr, time) else ca.SX(0)
    for s in ca.symvar(expr):
        entry = lookup(s)
        if isinstance(entry, Var):
            out = out + ca.jacobian(expr, s) * entry.der_sym
        elif isinstance(entry, DerMarker):
            raise ModelError(f"der() of an expression containing {entry.full_name}: second "
                             f"derivatives must be declared as variables")
    return out


def substitute(expr, v, vdef):
    """``casadi.substitute`` that tolerates structural zeros in ``vdef``."""
    vdef = ca.densify(ca.SX(vdef)) if not isinstance(vdef, ca.DM) else ca.densify(vdef)
    return ca.substitute(ca.SX(expr), ca.SX(v), ca.SX(vdef))


def residual(eq):
    """Residual ``lhs - rhs`` of an equation written ``lhs == rhs`` (or an expression = 0)."""
    if isinstance(eq, bool):
        raise ModelError("an equation evaluated to a Python bool; write it with CasADi "
                         "expressions on at least one side of ==")
    e = ca.SX(eq)
    if e.numel() != 1:
        raise ModelError(f"equations must be scalar, got shape {e.shape}")
    if e.is_op(ca.OP_EQ):
        return e.dep(0) - e.dep(1)
    return e


def piecewise(breaks, pieces):
    """A function of time made of ``len(breaks) + 1`` pieces.

    ``pieces[k]`` holds for ``breaks[k-1] <= time < breaks[k]``. The piece is chosen with
    ``segment_time``, so it never changes inside an integration segment; declare ``breaks`` in the
    component's ``time_events()`` so that segments end there.
    """
    if len(pieces) != len(breaks) + 1:
        raise ModelError("piecewise() needs one piece more than breakpoints")
    out = ca.SX(pieces[-1])
    for b, p in zip(reversed(list(breaks)), reversed(list(pieces[:-1])), strict=True):
        out = ca.if_else(segment_time < b, p, out)
    return out


def linear_table(xs, ys, x, extrapolate=True):
    """``y(x)`` interpolated linearly in the table ``(xs[k], ys[k])`` (``xs`` increasing numbers,
    ``ys`` numbers or expressions); beyond the ends extrapolated from the two nearest rows
    (``extrapolate``, MSL's ``LastTwoPoints``) or held. One row is a constant."""
    xs, ys = [float(v) for v in xs], list(ys)
    if len(xs) == 1:
        return ca.SX(ys[0])

    def seg(k):
        return ys[k] + (ys[k + 1] - ys[k]) * (x - xs[k]) / (xs[k + 1] - xs[k])

    out = seg(len(xs) - 2) if extrapolate else ca.if_else(x < xs[-1], seg(len(xs) - 2), ys[-1])
    for k in range(len(xs) - 3, -1, -1):
        out = ca.if_else(x < xs[k + 1], seg(k), out)
    if not extrapolate:
        out = ca.if_else(x < xs[0], ys[0], out)
    return out

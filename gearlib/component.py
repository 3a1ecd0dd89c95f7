"""Components, models and connections.

A component declares, as class attributes, its parameters (``Parameter``), ports (``Flange``,
``Pin``, ``RealInput`` ...) and variables (``Variable``), and returns its equations from
``equations()``. Components nest: assigning a component to an attribute of another (``self.R =
Resistor(R=4)``) makes it a named child, and ``self.connect(a, b)`` joins ports. A ``Model`` is a
top-level component.

Optional hooks, all returning CasADi expressions of the component's own symbols:

- ``modes()``: a :class:`ModeSet` for components with discrete modes (friction elements);
- ``time_events()``: times (expressions of parameters) at which an input is discontinuous or kinked,
  or :class:`Periodic` series of them;
- ``stored_energy()``, ``dissipated_power()``, ``supplied_power()``: for the energy audit.
"""
from __future__ import annotations

import casadi as ca

from .connectors import Connector, ConnectorSpec
from .errors import ModelError, ParameterError
from .symbolic import REQUIRED, OptionSpec, Param, ParameterSpec, Var, VariableSpec, lookup

_DECL = (ParameterSpec, VariableSpec, ConnectorSpec, OptionSpec)


class Hold:
    """Mode equation: ``expr`` keeps the value it had when the mode was entered.

    ``Hold(flange_b.phi - flange_a.phi)`` makes a stuck clutch a rigid constraint with an offset;
    the flattener eliminates it like a gear (one state fewer).

    ``reaction`` (the torque the hold carries, conjugate to ``expr``: its power is ``reaction *
    der(expr)``) and ``capacity`` (a positive expression, the most it can carry) let stuck
    elements share a torque that rigid-body mechanics leaves open. Where holds close a kinematic
    loop (``sum_j n_j expr_j`` constant, e.g. two clutches in parallel), each redundant hold is
    replaced by the compatibility of torsional springs whose stiffnesses are proportional to the
    capacities: ``sum_j n_j reaction_j / capacity_j = 0``. Elements in parallel then carry the same
    fraction of their capacities. Without ``reaction`` and ``capacity`` such a loop is an error.
    """

    def __init__(self, expr, label="hold", reaction=None, capacity=None):
        self.expr = ca.SX(expr)
        self.label = label
        if (reaction is None) != (capacity is None):
            raise ModelError(f"Hold {label!r}: give both reaction and capacity, or neither")
        self.reaction = None if reaction is None else ca.SX(reaction)
        self.capacity = None if capacity is None else ca.SX(capacity)


class Invariant:
    """Condition ``expr >= 0`` that must hold while a mode is active.

    When it is about to fail, the simulator stops and looks for the next consistent mode.
    ``nominal`` is the size of ``expr`` in normal operation (for event tolerances). A mode is
    consistent on the boundary ``expr = 0`` if ``der(expr) >= 0``; with ``strict`` only if
    ``der(expr) > 0`` (a sliding element at zero slip must actually start to slide). ``slip``
    (default: ``strict``) marks the sign of a slip speed: the invariants that pinned sliding
    waives (:class:`Pinned`) and whose nominal scales the at-rest check of locking; a strict
    invariant that is no slip (a clutch's ``fn > 0``) passes ``slip=False``.
    """

    def __init__(self, expr, label, nominal=1.0, strict=False, slip=None):
        self.expr = ca.SX(expr)
        self.label = label
        self.nominal = nominal
        self.strict = strict
        self.slip = strict if slip is None else bool(slip)


class Periodic:
    """A series of time events ``first + k period`` for ``k = 0, 1, ...`` (``first`` and
    ``period`` [s] expressions of parameters, ``period > 0``), for ``time_events()`` of inputs
    that repeat without end (MSL's ``nperiod = -1``): each run declares those in its span."""

    def __init__(self, first, period):
        self.first = ca.SX(first)
        self.period = ca.SX(period)


class Pinned:
    """What a sliding mode does where the other constraints of a combination pin its slip.

    In a combination whose reduced equations make every slip invariant of the mode (a slip's
    sign, ``w_rel >= 0``) identically 0, with its rate (a clutch in a loop that another stuck
    element holds rigid), the element cannot slip however hard it is driven: it keeps the mode's
    equations (its friction torque at zero slip) and its other invariants, its slip invariants
    are waived, and ``invariant`` holds in their place. ``invariant.expr`` is evaluated as in the
    combination with this element in mode ``rigid`` (a mode with a :class:`Hold`), in which the
    element's kinematics are the same: e.g. ``tau - tau0_max >= 0``, the torque that the stuck
    element would carry beyond its capacity in the sliding direction. When it fails the element
    sticks back; when the element that pins it releases, the slip invariants apply again.
    """

    def __init__(self, rigid, invariant):
        if not isinstance(invariant, Invariant):
            raise ModelError(f"Pinned: invariant must be an Invariant, got {invariant!r}")
        self.rigid = rigid
        self.invariant = invariant


class Mode:
    """One discrete mode: its equations (``==`` equations or :class:`Hold`), its invariants, and
    the modes to try, in order, when one of its invariants fails; ``pinned`` (a
    :class:`Pinned`): what a sliding mode does where other constraints pin its slip at zero."""

    def __init__(self, name, equations, invariants=(), successors=(), pinned=None):
        if pinned is not None and not isinstance(pinned, Pinned):
            raise ModelError(f"mode {name!r}: pinned must be a Pinned, got {pinned!r}")
        self.name = name
        self.equations = list(equations)
        self.invariants = list(invariants)
        self.successors = list(successors)
        self.pinned = pinned


class ModeSet:
    """The discrete modes of one component, keyed by integer code (MSL: -1, 0, 1, 2)."""

    def __init__(self, modes: dict, start_order=None):
        self.modes = dict(modes)
        self.start_order = list(start_order) if start_order is not None else list(self.modes)


def _collect_declarations(cls):
    decl = {}
    for base in reversed(cls.__mro__):
        for name, value in vars(base).items():
            if isinstance(value, _DECL):
                decl[name] = value
            elif name in decl:
                # an override with something else removes the declaration
                del decl[name]
    return decl


class Component:
    """Base class of all components (see module docstring).

    Class markers, read by the structural checks (:mod:`gearlib.checks`) before the equations
    are reduced; a subclass sets those that apply to it."""

    _declarations: dict = {}
    #: its flanges carry inertia (an Inertia, a Mass): a node that holds one has inertia
    inertial: bool = False
    #: it holds the motion of its flange (a Fixed, a speed source)
    fixes_motion: bool = False
    #: a force law of its flanges' relative motion joins them (springs, dampers, loads)
    compliant: bool = False
    #: tuples of port names that move rigidly together (both flanges of an inertia or a gear)
    rigid_groups: tuple = ()
    #: the flanges of a friction element that slide against each other or the support
    slip_flanges: tuple = ()
    #: conductive groups of its electrical pins (tuples of pin names); None: all pins joined
    pin_groups: tuple | None = None
    #: it gives its circuit the reference potential (a Ground)
    provides_reference: bool = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._declarations = _collect_declarations(cls)

    def __init__(self, name=None, **params):
        d = self.__dict__
        d["_name"] = name
        d["_parent"] = None
        d["_children"] = {}
        d["_ports"] = {}
        d["_vars"] = {}
        d["_params"] = {}
        d["_options"] = {}
        d["_connections"] = []
        d["_equations"] = []
        settable = [k for k, s in self._declarations.items() if isinstance(s, (ParameterSpec, OptionSpec))]
        unknown = sorted(set(params) - set(settable))
        if unknown:
            raise ParameterError(f"{self.describe()}: unknown parameter(s) {unknown}; "
                                 f"{type(self).__name__} has {sorted(settable)}")
        for key, spec in self._declarations.items():
            if isinstance(spec, OptionSpec):
                if key in params:
                    value = params.pop(key)
                elif spec.default is REQUIRED:
                    raise ParameterError(f"{self.describe()}: option {key!r} is required "
                                         f"({spec.description})")
                else:
                    value = spec.default
                self._options[key] = spec.validate(f"{self.describe()}: option {key}", value)
        for key, spec in self._declarations.items():
            if isinstance(spec, OptionSpec):
                continue
            if isinstance(spec, ParameterSpec):
                if key in params:
                    value = params.pop(key)
                elif spec.default is REQUIRED:
                    raise ParameterError(f"{self.describe()}: parameter {key!r} is required "
                                         f"({spec.description or spec.unit})")
                else:
                    value = spec.default
                self._params[key] = Param(key, self, spec, value)
            elif isinstance(spec, VariableSpec):
                if _condition_holds(spec.condition, self._options):
                    self._vars[key] = Var(key, self, spec)
            elif isinstance(spec, ConnectorSpec):
                if _condition_holds(spec.condition, self._options):
                    self._ports[key] = spec.make(self, key)
        self.build()

    # ---- structure -------------------------------------------------------------------------
    def build(self):
        """Create child components and internal connections (override in composite components)."""

    def equations(self):
        """Return this component's equations (``lhs == rhs`` expressions)."""
        return []

    def modes(self):
        return None

    def time_events(self):
        return []

    def structure_advice(self, message, root_of):
        """A sentence naming this component when its equations can explain the reduction's
        structural error ``message`` (``root_of(sym)``: the full name of the variable the
        mode-independent relations make ``sym`` an alias of, or None), else None. Appended to
        the error by :func:`gearlib.checks.advise_structure_error`."""
        return None

    def unused_parameters(self):
        """``{parameter name: reason}``: the parameters that the options and the values given
        when the component was built leave out of its equations (a clutch's ``cgeo`` where the
        disk geometry is given). A run that sets one is refused with the reason, and ``gearlib
        params`` marks it, instead of the value being accepted and ignored."""
        return {}

    def check_values(self, values):
        """Cross-parameter checks on the numeric values of a run (``{parameter name: value}``,
        ``None`` where not given; overrides applied). Raise ParameterError naming the component.
        Called whenever parameter values are fixed for a run (``FlatSystem.parameter_values``)."""

    def stored_energy(self):
        return 0

    def dissipated_power(self):
        return 0

    def supplied_power(self):
        return 0

    # ---- naming ----------------------------------------------------------------------------
    @property
    def name(self):
        return self._name

    @property
    def full_name(self):
        if self._parent is None:
            return ""  # the root model's name is not part of variable names
        pn = self._parent.full_name
        return f"{pn}.{self._name}" if pn else self._name

    def describe(self):
        fn = self.full_name if self._parent is not None else self._name
        return f"{type(self).__name__} {fn!r}" if fn else type(self).__name__

    def __getattr__(self, key):
        """Only for names that are neither attributes nor declarations: a misspelt port,
        parameter, variable or child is a MissingPortError (an AttributeError) naming the
        component and the names it has."""
        if key.startswith("_") or "_children" not in self.__dict__:
            raise AttributeError(key)
        if key in self._declarations:  # a declared port that does not exist: its own error
            return object.__getattribute__(self, key)
        from .connectors import MissingPortError
        from .errors import did_you_mean
        names = sorted(set(self._declarations) | set(self._children))
        raise MissingPortError(f"{self.describe()} has no port, parameter, variable or component "
                               f"{key!r}" + did_you_mean(key, names)
                               + f" ({type(self).__name__} has {', '.join(names) or 'none'})")

    def __setattr__(self, key, value):
        if isinstance(value, Component):
            self.add(key, value)
        elif key in self._declarations:
            raise ModelError(f"{self.describe()}: {key!r} is a declared parameter/port/variable; "
                             f"set parameters when constructing the component")
        else:
            object.__setattr__(self, key, value)

    def add(self, name, component):
        """Add ``component`` as a child called ``name`` and return it."""
        if not isinstance(component, Component):
            raise ModelError(f"{self.describe()}: {name!r} is not a component")
        if not name.isidentifier():
            raise ModelError(f"{self.describe()}: component name {name!r} is not an identifier")
        if name in self._children or name in self._declarations:
            raise ModelError(f"{self.describe()}: duplicate name {name!r}; each component in a "
                             f"model needs a unique name")
        if hasattr(type(self), name):
            raise ModelError(f"{self.describe()}: component name {name!r} would hide the "
                             f"{type(self).__name__} attribute or method {name!r}; choose another")
        if component._parent is not None:
            raise ModelError(f"{component.describe()} is already part of "
                             f"{component._parent.describe()}; create a new instance")
        component.__dict__["_parent"] = self
        component.__dict__["_name"] = name
        self._children[name] = component
        object.__setattr__(self, name, component)
        return component

    def __getitem__(self, path):
        """Child component or port by dotted path (``model["gearbox.clutch_low"]``)."""
        obj = self
        for part in path.split("."):
            if isinstance(obj, Component) and part in obj._children:
                obj = obj._children[part]
            elif isinstance(obj, Component) and part in obj._ports:
                obj = obj._ports[part]
            else:
                raise KeyError(f"{path!r}: no component or port {part!r} in {obj!r}")
        return obj

    # ---- connections -----------------------------------------------------------------------
    def connect(self, a, b):
        """Connect two ports (connector objects, or signal values ``block.y``)."""
        pa, pb = _as_port(self, a), _as_port(self, b)
        self._connections.append((pa, pb))

    def add_equation(self, eq):
        """Add an equation to this component (for ad-hoc models)."""
        self._equations.append(eq)

    # ---- iteration -------------------------------------------------------------------------
    def walk(self):
        """This component and all descendants, depth first."""
        yield self
        for child in self._children.values():
            yield from child.walk()

    def parameters(self):
        return dict(self._params)

    def param(self, name) -> Param:
        return self._params[name]

    def port(self, name) -> Connector:
        return self._ports[name]

    def __repr__(self):
        return f"<{self.describe()}>"


def _condition_holds(condition, options):
    if condition is None:
        return True
    if callable(condition):
        return bool(condition(options))
    return bool(options[condition])


def _as_port(owner, x):
    if isinstance(x, Connector):
        return x
    if isinstance(x, (ca.SX, ca.MX)) and x.numel() == 1 and x.is_symbolic():
        entry = lookup(x)
        if isinstance(entry, Var) and isinstance(entry.owner, Connector):
            return entry.owner
        if isinstance(entry, (Var, Param)) and isinstance(entry.owner, Component):
            kind = "variable" if isinstance(entry, Var) else "parameter"
            raise ModelError(f"{owner.describe()}: connect() takes ports, but {entry.full_name} is "
                             f"a {kind} of {entry.owner.describe()}; connect one of its ports "
                             f"({', '.join(entry.owner._ports) or 'it has none'}) instead"
                             + (", or measure the variable with a sensor" if kind == "variable"
                                else ""))
    raise ModelError(f"{owner.describe()}: connect() takes ports (e.g. J1.flange_b, or a signal "
                     f"such as source.y), got {x!r}")


class Model(Component):
    """A top-level model: ``m = Model("name"); m.J = Inertia(J=1); m.connect(...)``."""

    def __init__(self, name="model", **params):
        super().__init__(name, **params)

    def parameter(self, name, value, unit="1", description="", **checks):
        """Declare a model-level (free) parameter and return its symbol.

        Component parameters can then be expressions of it (``Inertia(J=2 * m.parameter(...))``),
        so one named value drives several components (``--set name=value``).
        """
        if name in self._params or name in self._children:
            raise ModelError(f"{self.describe()}: duplicate parameter name {name!r}")
        spec = ParameterSpec(value, unit, description, **checks)
        spec.name = name
        self._params[name] = Param(name, self, spec, value)
        return self._params[name].sym

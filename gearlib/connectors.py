"""Connectors (ports): Flange/Support (rotational), TransFlange/TransSupport (translational), Pin
(electrical), HeatPort (thermal), RealInput/RealOutput (signals).

Connection semantics are Modelica's: in a connection set the potential variables are equal and the
flow variables sum to zero; an unconnected connector carries zero flow. Signals: an input takes the
value of the one output in its set; an input with no output is an error.
"""
from __future__ import annotations

from .errors import ConnectorError
from .symbolic import Var, VariableSpec


class MissingPortError(ConnectorError, AttributeError):
    """A conditional port that the component's options do not create (also an AttributeError,
    so ``hasattr`` and ``getattr(..., default)`` keep working)."""


class ConnectorSpec:
    """Class-level declaration of a port of a component."""

    kind: type = None  # the Connector class

    def __init__(self, description="", *, required=False, condition=None):
        self.description = description
        self.required = required
        self.condition = condition  # name of an Option; the port exists only if it is true
        self.name = None

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        port = obj._ports.get(self.name)
        if port is None:
            if isinstance(self.condition, str):
                why = (f"it exists only with {self.condition}=True; build the component with "
                       f"{self.condition}=True to use it")
            else:
                opts = ", ".join(f"{k}={v!r}" for k, v in obj._options.items())
                why = (f"it does not exist with the options the component was built with "
                       f"({opts}); see the {type(obj).__name__} documentation")
            raise MissingPortError(f"{obj.describe()} has no port {self.name!r}: {why}")
        return port.var("").sym if port.is_signal else port

    def make(self, owner, name):
        return self.kind(name, owner, self)


class Connector:
    """A port instance. Subclasses list ``potentials`` and ``flows`` as (name, unit, description)."""

    domain = ""
    potentials: tuple = ()
    flows: tuple = ()
    is_signal = False
    #: its network needs a component with ``provides_reference`` (electrical pins: a Ground)
    needs_reference = False

    def __init__(self, name, owner, spec):
        self.name = name
        self.owner = owner
        self.spec = spec
        self._vars = {}
        for vname, unit, desc in self.potentials + self.flows:
            self._vars[vname] = Var(vname, self, VariableSpec(unit, desc))

    @property
    def full_name(self):
        return f"{self.owner.full_name}.{self.name}" if self.owner.full_name else self.name

    def describe(self):
        return f"{type(self).__name__} {self.full_name!r}"

    def var(self, name) -> Var:
        return self._vars[name]

    def __getattr__(self, item):
        vars_ = self.__dict__.get("_vars")
        if vars_ and item in vars_:
            return vars_[item].sym
        raise AttributeError(f"{type(self).__name__} has no variable {item!r}")

    def __repr__(self):
        return f"<{type(self).__name__} {self.full_name}>"


class _Rotational(Connector):
    domain = "rotational"
    potentials = (("phi", "rad", "absolute rotation angle"),)
    flows = (("tau", "N.m", "cut torque, positive into the component"),)


class FlangeConnector(_Rotational):
    pass


class SupportConnector(_Rotational):
    pass


class _Translational(Connector):
    domain = "translational"
    potentials = (("s", "m", "absolute position"),)
    flows = (("f", "N", "cut force, positive into the component"),)


class TransFlangeConnector(_Translational):
    pass


class TransSupportConnector(_Translational):
    pass


class PinConnector(Connector):
    domain = "electrical"
    needs_reference = True  # every circuit needs a ground (gearlib.checks)
    potentials = (("v", "V", "electric potential"),)
    flows = (("i", "A", "current, positive into the component"),)


class HeatPortConnector(Connector):
    domain = "thermal"
    # a network of heat ports needs a HeatCapacitor or a fixed temperature (gearlib.checks)
    needs_reference = True
    potentials = (("T", "K", "port temperature"),)
    flows = (("Q_flow", "W", "heat flow rate, positive into the component"),)


class _Signal(Connector):
    domain = "signal"
    is_signal = True
    direction = ""

    def __init__(self, name, owner, spec):
        super().__init__(name, owner, spec)
        self._vars[""] = Var("", self, VariableSpec(spec.unit, spec.description))


class RealInputConnector(_Signal):
    direction = "input"


class RealOutputConnector(_Signal):
    direction = "output"


class Flange(ConnectorSpec):
    """Rotational flange: angle ``phi`` [rad] (potential), torque ``tau`` [N.m] (flow)."""
    kind = FlangeConnector


class Support(ConnectorSpec):
    """Rotational support (housing) flange, connectable to any Flange."""
    kind = SupportConnector


class TransFlange(ConnectorSpec):
    """Translational flange: position ``s`` [m] (potential), force ``f`` [N] (flow, the cut force
    directed into the component)."""
    kind = TransFlangeConnector


class TransSupport(ConnectorSpec):
    """Translational support (housing) flange, connectable to any TransFlange."""
    kind = TransSupportConnector


class Pin(ConnectorSpec):
    """Electrical pin: potential ``v`` [V], current ``i`` [A] (flow)."""
    kind = PinConnector


class HeatPort(ConnectorSpec):
    """Thermal port (MSL ``HeatTransfer.Interfaces.HeatPort``): temperature ``T`` [K]
    (potential), heat flow rate ``Q_flow`` [W] (flow, positive into the component)."""
    kind = HeatPortConnector


class _SignalSpec(ConnectorSpec):
    def __init__(self, unit="1", description="", *, required=True, condition=None):
        super().__init__(description, required=required, condition=condition)
        self.unit = unit


class RealInput(_SignalSpec):
    """Real signal input. Accessing it in equations gives its value."""
    kind = RealInputConnector


class RealOutput(_SignalSpec):
    """Real signal output. Accessing it in equations gives its value."""
    kind = RealOutputConnector


#: The components that couple two domains, for the message of a connection between them.
_COUPLERS = {
    frozenset(("electrical", "rotational")): "an EMF or DCMotor couples the electrical and "
                                             "rotational domains",
    frozenset(("rotational", "translational")): "an IdealRollingWheel or IdealGearR2T "
                                                "(gearlib.components.translational) couples the "
                                                "rotational and translational domains",
    frozenset(("signal", "rotational")): "a sensor or a Torque source couples signals and "
                                         "flanges",
    frozenset(("signal", "translational")): "a translational sensor or a Force source couples "
                                            "signals and flanges",
    frozenset(("signal", "thermal")): "a TemperatureSensor, HeatFlowSensor, PrescribedHeatFlow or "
                                      "Convection (gearlib.components.thermal) couples signals "
                                      "and heat ports",
}
_THERMAL = ("a lossy element built with use_heat_port=True (a Clutch, Damper, Resistor, ...) "
            "sends its loss out of its heat_port, which connects only to heat ports (a "
            "HeatCapacitor, ThermalConductor, FixedTemperature, ... of "
            "gearlib.components.thermal)")


def coupling_hint(domain_a: str, domain_b: str) -> str:
    """What joins ``domain_a`` and ``domain_b`` (for the error of a connection between them)."""
    hint = _COUPLERS.get(frozenset((domain_a, domain_b)))
    if hint is None and "thermal" in (domain_a, domain_b):
        hint = _THERMAL
    if hint is None:
        hint = ("an EMF or DCMotor couples the electrical and rotational domains, an "
                "IdealRollingWheel or IdealGearR2T the rotational and translational ones, a "
                "sensor or a source couples signals and flanges")
    return hint

"""Lumped heat transfer (Modelica.Thermal.HeatTransfer) and the heat ports of lossy elements.

Connector: :class:`gearlib.HeatPort`, temperature ``T`` [K] (potential) and heat flow rate
``Q_flow`` [W] (flow, positive *into* the component). Temperatures are absolute, in kelvin;
:func:`from_degC` / :func:`to_degC` convert at the boundary.

Components:

- :class:`HeatCapacitor` ``C der(T) = port.Q_flow`` (the state of a thermal network);
- :class:`ThermalConductor` ``Q_flow = G (port_a.T - port_b.T)`` and :class:`Convection`
  ``Q_flow = Gc (solid.T - fluid.T)`` with ``Gc`` an input signal;
- boundaries :class:`FixedTemperature`, :class:`PrescribedTemperature` (an input signal) and
  :class:`PrescribedHeatFlow` (an input signal, MSL's optional ``T_ref``/``alpha`` included);
- sensors :class:`TemperatureSensor`, :class:`HeatFlowSensor`.

**Heat ports of lossy elements** (:class:`ConditionalHeatPort`, MSL
``PartialElementaryConditionalHeatPort``): every element that dissipates (friction elements,
LossyGear, dampers, ElastoBacklash, Resistor, the speed-dependent loads, RoadLoad) takes the
option ``use_heat_port`` (default False). With it the element gets a required port
``heat_port`` and a variable ``loss_power`` [W], with

    loss_power = (the element's loss, as its dissipated_power without the port),
    heat_port.Q_flow = -loss_power

(the loss leaves the element as heat; ``heat_port.T`` is the element's temperature). Without it
nothing changes.

**Energy audit** (``Simulator(energy=True)``): ``E - E0 = supplied - dissipated`` holds with the
thermal domain included because the heat is counted where it ends up, not where it is made:

- an element with ``use_heat_port=True`` declares no dissipated power (its loss is not lost, it
  flows into the thermal network);
- a :class:`HeatCapacitor` stores ``C (T - T0)`` [J] (its internal energy relative to its start
  temperature; the constant is irrelevant to ``E - E0``);
- heat leaving the model through a :class:`FixedTemperature` or :class:`PrescribedTemperature`
  (its ``port.Q_flow``, the flow into the boundary) is dissipated power (negative where the
  boundary heats the model); a :class:`PrescribedHeatFlow` supplies ``-port.Q_flow``;
- conductors, convection and sensors store nothing and pass on what they take in.

**Well-posedness** (:func:`gearlib.checks.check_references`): a thermal network (heat ports
joined by connections and through conductors) needs a HeatCapacitor or a fixed/prescribed
temperature. Conductors alone fix only temperature differences, and the loss an element puts
into such a network has nowhere to go; the flattener names the network instead of failing with
an anonymous singular system.
"""
from __future__ import annotations

from gearlib import (Component, HeatPort, Option, Parameter, RealInput, RealOutput, Variable,
                     der)

__all__ = ["ConditionalHeatPort", "HeatCapacitor", "ThermalConductor", "Convection",
           "FixedTemperature", "PrescribedTemperature", "PrescribedHeatFlow",
           "TemperatureSensor", "HeatFlowSensor", "from_degC", "to_degC", "T_ZERO_DEGC"]

#: 0 degC in kelvin
T_ZERO_DEGC = 273.15


def from_degC(t_degC: float) -> float:
    """A Celsius temperature in kelvin: ``t + 273.15``."""
    return t_degC + T_ZERO_DEGC


def to_degC(t_K):
    """A kelvin temperature (a number or an array) in degrees Celsius: ``T - 273.15``."""
    return t_K - T_ZERO_DEGC


class ConditionalHeatPort(Component):
    """Partial class of a lossy element with an optional heat port (module docstring).

    Defined in subclasses: ``loss()``, the element's loss power [W] (an expression of its own
    symbols, ``>= 0`` for a passive element). Given in this class: with ``use_heat_port=True`` the
    required port ``heat_port`` and the variable ``loss_power`` [W], and the equations
    ``heat_port_equations()`` (``loss_power = loss()``, ``heat_port.Q_flow = -loss_power``), which
    the subclass's ``equations()`` includes. ``dissipated_power()`` is ``loss()`` without the port
    and 0 with it (the heat is then counted in the thermal network).

    Parameters:
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
    """

    use_heat_port = Option(False, "True: the loss flows out of a heat port (heat_port) as heat",
                           choices=(False, True))
    heat_port = HeatPort("the element's loss leaves here as heat (heat_port.Q_flow = "
                         "-loss_power)", required=True, condition="use_heat_port")
    loss_power = Variable("W", "loss power leaving through heat_port (> 0: heat flows out)",
                          condition="use_heat_port")

    def loss(self):
        """The element's loss power [W]."""
        raise NotImplementedError(f"{type(self).__name__} must define loss()")

    def heat_port_equations(self) -> list:
        """``loss_power = loss()`` and ``heat_port.Q_flow = -loss_power`` with the heat port,
        none without."""
        if not self.use_heat_port:
            return []
        return [self.loss_power == self.loss(), self.heat_port.Q_flow == -self.loss_power]

    def dissipated_power(self):
        return 0 if self.use_heat_port else self.loss()


# ---- components -----------------------------------------------------------------------------
class HeatCapacitor(Component):
    """Lumped heat capacity (MSL ``HeatCapacitor``): ``T = port.T``, ``C der(T) = port.Q_flow``.

    ``C = c_p m``; ``T0`` is the initial temperature (fixed). The variables ``T`` [K] (a state) and
    ``der_T`` [K/s] are in the results. Stores ``C (T - T0)`` [J]. Provides its network's
    reference (its temperature is a state).

    Parameters:
        C: Heat capacity (c_p m). Unit `J/K`; required; must be positive.
        T0: Initial temperature (fixed). Unit `K`; default `293.15`; must be positive.

    Ports:
        - `port` (HeatPort): heat flows in here.
    """

    provides_reference = True  # read by gearlib.checks
    C = Parameter(description="heat capacity (c_p m)", unit="J/K", positive=True)
    T0 = Parameter(293.15, "K", "initial temperature (fixed)", positive=True)
    port = HeatPort("heat flows in here")
    T = Variable("K", "temperature", start="T0", state=2, nominal=300.0)
    der_T = Variable("K/s", "rate of change of the temperature")

    def equations(self):
        return [self.T == self.port.T,
                self.der_T == der(self.T),
                self.C * self.der_T == self.port.Q_flow]

    def stored_energy(self):
        return self.C * (self.T - self.T0)


class _Element1D(Component):
    """Two heat ports passing a heat flow rate ``Q_flow`` from ``port_a`` to ``port_b``
    without storing it: ``dT = port_a.T - port_b.T``, ``port_a.Q_flow = Q_flow``,
    ``port_b.Q_flow = -Q_flow``."""

    Q_flow = Variable("W", "heat flow rate from port_a to port_b")
    dT = Variable("K", "port_a.T - port_b.T")

    def element_equations(self, a, b):
        return [self.dT == a.T - b.T, a.Q_flow == self.Q_flow, b.Q_flow == -self.Q_flow]


class ThermalConductor(_Element1D):
    """Lumped thermal conductor (MSL ``ThermalConductor``): ``Q_flow = G dT``, ``dT = port_a.T -
    port_b.T``, ``port_a.Q_flow = Q_flow = -port_b.Q_flow``.

    ``G = k A / L`` for a slab.

    Parameters:
        G: Thermal conductance. Unit `W/K`; required; must be non-negative.

    Ports:
        - `port_a` (HeatPort): hot side (Q_flow > 0 flows from here to port_b).
        - `port_b` (HeatPort): cold side.
    """

    G = Parameter(description="thermal conductance", unit="W/K", nonnegative=True)
    port_a = HeatPort("hot side (Q_flow > 0 flows from here to port_b)")
    port_b = HeatPort("cold side")

    def equations(self):
        return self.element_equations(self.port_a, self.port_b) + [self.Q_flow == self.G * self.dT]


class Convection(_Element1D):
    """Linear convection between a solid and a fluid (MSL ``Convection``): ``Q_flow = Gc dT``,
    ``dT = solid.T - fluid.T``, ``solid.Q_flow = Q_flow = -fluid.Q_flow``.

    The input ``Gc`` is the convective conductance ``h A`` (for example from a fan speed).


    Ports:
        - `solid` (HeatPort): solid side.
        - `fluid` (HeatPort): fluid side.
        - `Gc` (RealInput, W/K): convective thermal conductance; must be connected.
    """

    solid = HeatPort("solid side")
    fluid = HeatPort("fluid side")
    Gc = RealInput("W/K", "convective thermal conductance")

    def equations(self):
        return self.element_equations(self.solid, self.fluid) + [self.Q_flow == self.Gc * self.dT]


class FixedTemperature(Component):
    """Fixed temperature boundary (MSL ``FixedTemperature``): ``port.T = T``.

    The heat flowing into it, ``port.Q_flow`` [W], leaves the model: declared as dissipated power
    (negative while the boundary heats the model). Provides its network's reference.

    Parameters:
        T: Fixed temperature. Unit `K`; required; must be positive.

    Ports:
        - `port` (HeatPort): boundary.
    """

    provides_reference = True  # read by gearlib.checks
    T = Parameter(description="fixed temperature", unit="K", positive=True)
    port = HeatPort("boundary")

    def equations(self):
        return [self.port.T == self.T]

    def dissipated_power(self):
        return self.port.Q_flow


class PrescribedTemperature(Component):
    """Temperature boundary from a signal (MSL ``PrescribedTemperature``): ``port.T = T``.

    Energy as :class:`FixedTemperature`.


    Ports:
        - `T` (RealInput, K): prescribed temperature; must be connected.
        - `port` (HeatPort): boundary.
    """

    provides_reference = True  # read by gearlib.checks
    T = RealInput("K", "prescribed temperature")
    port = HeatPort("boundary")

    def equations(self):
        return [self.port.T == self.T]

    def dissipated_power(self):
        return self.port.Q_flow


class PrescribedHeatFlow(Component):
    """Heat flow rate from a signal into the model (MSL ``PrescribedHeatFlow``): ``port.Q_flow =
    -Q_flow (1 + alpha (port.T - T_ref))``, so a positive ``Q_flow`` heats the component it is
    connected to.

    ``alpha = 0`` is no temperature dependence, as MSL's. Supplies ``-port.Q_flow`` [W]. It does
    not fix a temperature: its network needs a capacitor or a temperature boundary.

    Parameters:
        T_ref: Reference temperature of the temperature dependence. Unit `K`; default `293.15`;
            must be positive.
        alpha: Temperature coefficient of the heat flow rate. Unit `1/K`; default `0.0`.

    Ports:
        - `Q_flow` (RealInput, W): heat flow rate into the model at T_ref; must be connected.
        - `port` (HeatPort): heat leaves the source here.
    """

    T_ref = Parameter(293.15, "K", "reference temperature of the temperature dependence",
                      positive=True)
    alpha = Parameter(0.0, "1/K", "temperature coefficient of the heat flow rate")
    Q_flow = RealInput("W", "heat flow rate into the model at T_ref")
    port = HeatPort("heat leaves the source here")

    def equations(self):
        return [self.port.Q_flow == -self.Q_flow * (1 + self.alpha * (self.port.T - self.T_ref))]

    def supplied_power(self):
        return -self.port.Q_flow


class TemperatureSensor(Component):
    """Absolute temperature (MSL ``TemperatureSensor``): ``T = port.T`` [K], ``port.Q_flow = 0``.


    Ports:
        - `port` (HeatPort): measured port.
        - `T` (RealOutput, K): absolute temperature.
    """

    port = HeatPort("measured port")
    T = RealOutput("K", "absolute temperature")

    def equations(self):
        return [self.T == self.port.T, self.port.Q_flow == 0]


class HeatFlowSensor(Component):
    """Heat flow rate through an ideal cut (MSL ``HeatFlowSensor``): ``port_a.T = port_b.T``,
    ``port_a.Q_flow + port_b.Q_flow = 0``, ``Q_flow = port_a.Q_flow`` [W] (positive from port_a to
    port_b).


    Ports:
        - `port_a` (HeatPort): heat enters here (Q_flow > 0).
        - `port_b` (HeatPort): heat leaves here.
        - `Q_flow` (RealOutput, W): heat flow rate from port_a to port_b.
    """

    port_a = HeatPort("heat enters here (Q_flow > 0)")
    port_b = HeatPort("heat leaves here")
    Q_flow = RealOutput("W", "heat flow rate from port_a to port_b")

    def equations(self):
        return [self.port_a.T == self.port_b.T,
                self.port_a.Q_flow + self.port_b.Q_flow == 0,
                self.Q_flow == self.port_a.Q_flow]

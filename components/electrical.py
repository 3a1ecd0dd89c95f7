"""Analog electrical circuits and the electromechanical converter (Modelica.Electrical.Analog).

Sign conventions (MSL): a pin's current ``i`` is positive *into* the component; a two-pin element
has ``v = p.v - n.v`` [V], ``i = p.i`` [A] and ``p.i + n.i = 0``, so ``v i`` is the power it
absorbs. Every circuit needs a reference potential (a :class:`Ground`); the flattener reports a
floating circuit as a structural error naming its components.

``EMF`` follows Modelica.Electrical.Analog.Basic.RotationalEMF: ``v = k_emf w`` and
``flange.tau = -k_t i`` with ``w`` the flange speed relative to the support. ``DCMotor`` is the
armature circuit R + L + EMF driving a rotor inertia (paper Eq. 12a).
"""
from __future__ import annotations

from gearlib import (Component, Flange, Option, Parameter, Pin, RealInput, RealOutput, Support,
                     Variable, der)

from .rotational import Inertia
from .thermal import ConditionalHeatPort

__all__ = [
    "Ground", "OnePort", "Resistor", "Inductor", "SignalVoltage", "VoltageSource",
    "ConstantVoltage", "CurrentSensor", "VoltageSensor", "EMF", "DCMotor",
]


class Ground(Component):
    """Reference potential: ``p.v = 0`` [V]. Every circuit needs one.


    Ports:
        - `p` (Pin): grounded pin.
    """

    provides_reference = True  # read by gearlib.checks (floating-circuit check)
    p = Pin("grounded pin")

    def equations(self):
        return [self.p.v == 0]


class OnePort(Component):
    """Two pins with ``v = p.v - n.v``, ``i = p.i``, ``p.i + n.i = 0``.


    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
    """

    p = Pin("positive pin")
    n = Pin("negative pin")
    v = Variable("V", "voltage drop p.v - n.v")
    i = Variable("A", "current from p to n through the element")

    def port_equations(self):
        return [self.v == self.p.v - self.n.v,
                0 == self.p.i + self.n.i,
                self.i == self.p.i]


class Resistor(OnePort, ConditionalHeatPort):
    """Ideal resistor: ``v = R i``, R [Ohm] > 0; dissipates ``R i^2`` [W] (with
    ``use_heat_port=True`` the loss flows out of ``heat_port``, see
    :class:`~gearlib.components.thermal.ConditionalHeatPort`; R does not depend on the
    temperature).

    Parameters:
        R: Resistance. Unit `Ohm`; required; must be positive.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
    """

    R = Parameter(description="resistance", unit="Ohm", positive=True)

    def equations(self):
        return self.port_equations() + [self.v == self.R * self.i] + self.heat_port_equations()

    def loss(self):
        return self.R * self.i ** 2


class Inductor(OnePort):
    """Ideal inductor: ``L der(i) = v``, L [H] > 0; stores ``L i^2 / 2`` [J].

    ``i0`` [A] fixes the initial current when given.

    Parameters:
        L: Inductance. Unit `H`; required; must be positive.
        i0: Initial current (fixed if given). Unit `A`; default: not given.

    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
    """

    L = Parameter(description="inductance", unit="H", positive=True)
    i0 = Parameter(None, "A", "initial current (fixed if given)")
    i = Variable("A", "current from p to n", start="i0", state=1)

    def equations(self):
        return self.port_equations() + [self.L * der(self.i) == self.v]

    def stored_energy(self):
        return 0.5 * self.L * self.i ** 2


class SignalVoltage(OnePort):
    """Voltage source driven by a signal: ``v = p.v - n.v = v_in`` [V].

    The current ``i`` flows from p to n *inside* the source, so the power it delivers to the
    circuit is ``-v i`` [W] (declared as supplied power).


    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
        - `v_in` (RealInput, V): source voltage; must be connected.
    """

    v_in = RealInput("V", "source voltage")

    def equations(self):
        return self.port_equations() + [self.v == self.v_in]

    def supplied_power(self):
        return -self.v * self.i


#: Alias of :class:`SignalVoltage` (the name used in the issue).
VoltageSource = SignalVoltage


class ConstantVoltage(OnePort):
    """Constant voltage source ``v = V`` [V]; delivers ``-v i`` [W].

    Parameters:
        V: Source voltage. Unit `V`; required.

    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
    """

    V = Parameter(description="source voltage", unit="V")

    def equations(self):
        return self.port_equations() + [self.v == self.V]

    def supplied_power(self):
        return -self.v * self.i


class CurrentSensor(Component):
    """Ideal ammeter in series: ``p.v = n.v``, output ``i = p.i`` [A] (from p to n).


    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
        - `i` (RealOutput, A): current from p to n.
    """

    p = Pin("positive pin")
    n = Pin("negative pin")
    i = RealOutput("A", "current from p to n")

    def equations(self):
        return [self.p.v == self.n.v, 0 == self.p.i + self.n.i, self.i == self.p.i]


class VoltageSensor(Component):
    """Ideal voltmeter: no current, output ``v = p.v - n.v`` [V].


    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
        - `v` (RealOutput, V): voltage p.v - n.v.
    """

    # No current flows through it, so it does not join the circuits at its pins into one (a
    # floating circuit measured against a grounded one is still floating).
    pin_groups = (("p",), ("n",))
    p = Pin("positive pin")
    n = Pin("negative pin")
    v = RealOutput("V", "voltage p.v - n.v")

    def equations(self):
        return [self.p.i == 0, self.n.i == 0, self.v == self.p.v - self.n.v]


class EMF(OnePort):
    """Electromechanical converter (MSL RotationalEMF, with separate constants).

    ``v = k_emf w`` [V], ``flange.tau = -k_t i`` [N.m], ``w = der(flange.phi - support.phi)``
    [rad/s]. The support (fixed frame without ``use_support``) takes ``support.tau = k_t i``.
    It absorbs ``k_emf w i`` electrically and delivers ``k_t i w`` mechanically; with
    ``k_t != k_emf`` the difference ``(k_t - k_emf) i w`` is declared as supplied power so that
    the energy audit closes (``k_t = k_emf`` in SI is the power-conserving ideal converter).

    Parameters:
        k_emf: Back-EMF constant. Unit `V.s/rad`; required; must be positive.
        k_t: Torque constant (default: k_emf). Unit `N.m/A`; default: not given; must be
            positive.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `p` (Pin): positive pin.
        - `n` (Pin): negative pin.
        - `flange` (Flange): rotor flange.
        - `support` (Support): stator (housing); only with `use_support=True`; must be
            connected.
    """

    k_emf = Parameter(description="back-EMF constant", unit="V.s/rad", positive=True)
    k_t = Parameter(None, "N.m/A", "torque constant (default: k_emf)", positive=True)
    use_support = Option(False, "True: a support flange carries the reaction torque")
    flange = Flange("rotor flange")
    support = Support("stator (housing)", required=True, condition="use_support")
    w = Variable("rad/s", "rotor speed relative to the support")
    tau = Variable("N.m", "electrical torque on the rotor, k_t i")

    def torque_constant(self):
        return self.k_t if self._params["k_t"].given else self.k_emf

    def phi_support(self):
        return self.support.phi if self.use_support else 0

    def equations(self):
        eqs = self.port_equations() + [
            self.w == der(self.flange.phi) - der(self.phi_support()),
            self.v == self.k_emf * self.w,
            self.tau == self.torque_constant() * self.i,
            self.flange.tau == -self.tau,
        ]
        if self.use_support:
            eqs.append(self.support.tau == self.tau)
        return eqs

    def supplied_power(self):
        return (self.torque_constant() - self.k_emf) * self.i * self.w


class DCMotor(Component):
    """Permanent-magnet DC motor (paper Eq. 12a): ``L di/dt + R i + k_emf w = v``, ``tau = k_t i``
    on the rotor of inertia ``J``.

    Built from :class:`Resistor` ``resistor``, :class:`Inductor` ``inductor``, :class:`EMF`
    ``emf`` and an :class:`~gearlib.components.rotational.Inertia` ``rotor``; ``v = p.v - n.v``.
    ``k_t`` defaults to ``k_emf``; ``i0``, ``w0`` and ``phi0`` fix initial values when given.

    Parameters:
        R: Armature resistance. Unit `Ohm`; required; must be positive.
        L: Armature inductance. Unit `H`; required; must be positive.
        k_emf: Back-EMF constant. Unit `V.s/rad`; required; must be positive.
        k_t: Torque constant (default: k_emf). Unit `N.m/A`; default: not given; must be
            positive.
        J: Rotor inertia. Unit `kg.m2`; required; must be positive.
        i0: Initial armature current (fixed if given). Unit `A`; default: not given.
        w0: Initial rotor speed (fixed if given). Unit `rad/s`; default: not given.
        phi0: Initial rotor angle (fixed if given). Unit `rad`; default: not given.
        use_support: True: a support flange carries the stator reaction torque. Build-time
            option; default `False`.

    Ports:
        - `p` (Pin): positive terminal.
        - `n` (Pin): negative terminal.
        - `flange` (Flange): motor shaft.
        - `support` (Support): stator (housing); only with `use_support=True`; must be
            connected.
    """

    R = Parameter(description="armature resistance", unit="Ohm", positive=True)
    L = Parameter(description="armature inductance", unit="H", positive=True)
    k_emf = Parameter(description="back-EMF constant", unit="V.s/rad", positive=True)
    k_t = Parameter(None, "N.m/A", "torque constant (default: k_emf)", positive=True)
    J = Parameter(description="rotor inertia", unit="kg.m2", positive=True)
    i0 = Parameter(None, "A", "initial armature current (fixed if given)")
    w0 = Parameter(None, "rad/s", "initial rotor speed (fixed if given)")
    phi0 = Parameter(None, "rad", "initial rotor angle (fixed if given)")
    use_support = Option(False, "True: a support flange carries the stator reaction torque")
    p = Pin("positive terminal")
    n = Pin("negative terminal")
    flange = Flange("motor shaft")
    support = Support("stator (housing)", required=True, condition="use_support")

    def _opt(self, name):
        par = self._params[name]
        return par.sym if par.given else None

    def build(self):
        self.resistor = Resistor(R=self.R)
        self.inductor = Inductor(L=self.L, i0=self._opt("i0"))
        self.emf = EMF(k_emf=self.k_emf, k_t=self._opt("k_t"), use_support=self.use_support)
        self.rotor = Inertia(J=self.J, w0=self._opt("w0"), phi0=self._opt("phi0"))
        self.connect(self.p, self.resistor.p)
        self.connect(self.resistor.n, self.inductor.p)
        self.connect(self.inductor.n, self.emf.p)
        self.connect(self.emf.n, self.n)
        self.connect(self.emf.flange, self.rotor.flange_a)
        self.connect(self.rotor.flange_b, self.flange)
        if self.use_support:
            self.connect(self.emf.support, self.support)

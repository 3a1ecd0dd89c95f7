"""1-D translational mechanics (Modelica.Mechanics.Translational conventions, MSL 4.x) and the
converters between rotation and translation, for vehicle models.

Connectors: :class:`gearlib.TransFlange` / :class:`gearlib.TransSupport`, with the absolute
position ``s`` [m] (potential) and the cut force ``f`` [N] (flow, positive into the component).
A translational flange joins only translational flanges and supports; joining it to a rotational
flange is a :class:`~gearlib.ConnectorError` (use :class:`IdealRollingWheel` or
:class:`IdealGearR2T`).

Sign conventions (as MSL): ``s_rel = flange_b.s - flange_a.s``, ``v_rel = der(s_rel)``;
compliant elements transmit ``f`` with ``flange_b.f = f`` and ``flange_a.f = -f`` (``f > 0``
pulls the flanges together, a stretched spring). A force source's ``f`` drives its flange
(``flange.f = -f``: ``f > 0`` pushes the connected mass in the positive direction). Sources and
sensors with one flange have an optional ``support`` (``use_support=True``); without it the
fixed frame is the support. Speeds of one-flange elements are relative to the support.

Components:

- :class:`Fixed` (``flange.s = s0``), :class:`Mass` (``m a = flange_a.f + flange_b.f``),
  :class:`Spring`, :class:`Damper`, :class:`SpringDamper`;
- sources :class:`Force` (signal input), :class:`ConstantForce`,
  :class:`QuadraticSpeedDependentForce`, and the vehicle road load :class:`RoadLoad` (rolling
  resistance, grade and aerodynamic drag);
- sensors :class:`PositionSensor`, :class:`SpeedSensor`, :class:`ForceSensor`,
  :class:`PowerSensor`;
- converters :class:`IdealGearR2T` (rack and pinion, spindle: ``phi = ratio s``) and
  :class:`IdealRollingWheel` (``s = radius phi``), with a rotational flange ``flangeR`` and a
  translational flange ``flangeT`` (MSL 4.x names), optional supports ``supportR`` /
  ``supportT``. Both are rigid linear relations with constant coefficients between an angle and
  a position: the flattener eliminates them like an IdealGear (a wheel inertia and a vehicle
  mass on the two sides give one pair of states, the equivalent inertia ``J + m radius^2``).

Energy audit (``Simulator(energy=True)``): a Mass stores ``m v^2 / 2``, springs ``c (s_rel -
s_rel0)^2 / 2``, the RoadLoad the potential energy of the grade ``m g sin(grade) s``; dampers
and the rolling and aerodynamic resistance dissipate; force sources supply ``f v``.

A vehicle: a wheel :class:`~gearlib.components.rotational.Inertia` driven by a torque, an
:class:`IdealRollingWheel` from its flange to a :class:`Mass` (the vehicle), and a
:class:`RoadLoad` on the mass::

    m.wheel = Inertia(J=1.2, phi0=0.0, w0=0.0)
    m.tyre = IdealRollingWheel(radius=0.3)
    m.car = Mass(m=1200.0)
    m.road = RoadLoad(m_vehicle=1200.0, c_r=0.012, c_d=0.3, area=2.2)
    m.connect(m.wheel.flange_b, m.tyre.flangeR)
    m.connect(m.tyre.flangeT, m.car.flange_a)
    m.connect(m.car.flange_b, m.road.flange)
"""
from __future__ import annotations

import math

import casadi as ca

from gearlib import (Component, Flange, Option, Parameter, RealInput, RealOutput, Support,
                     TransFlange, TransSupport, Variable, der)

from .thermal import ConditionalHeatPort

__all__ = ["PartialTwoFlanges", "PartialCompliant", "PartialOneFlangeAndSupport", "PartialForce",
           "PartialElementaryRotationalToTranslational", "Fixed", "Mass", "Spring", "Damper",
           "SpringDamper", "Force", "ConstantForce", "QuadraticSpeedDependentForce", "RoadLoad",
           "PositionSensor", "SpeedSensor", "ForceSensor", "PowerSensor", "IdealGearR2T",
           "IdealRollingWheel", "G_N", "floating_chain"]

#: Standard acceleration of gravity [m/s2].
G_N = 9.80665


# ---- structural advice ----------------------------------------------------------------------
def _anchors(comp) -> bool:
    """Whether ``comp`` gives a translational chain its position: a mass (a state with its
    initial condition), a prescribed position, or a converter to another domain (whose other
    side decides)."""
    cls = type(comp)
    if getattr(cls, "inertial", False) or getattr(cls, "fixes_motion", False):
        return True
    return any(p.domain not in ("translational", "signal") for p in comp._ports.values())


def floating_chain(comp):
    """The translational ports in the chain of ``comp`` (joined by connections and through the
    components' translational flanges), or None where a component of the chain anchors it (see
    :func:`_anchors`) or ``comp`` is not the first of the chain's components in the model.

    A chain of massless elements (springs, dampers, force sources, sensors) with neither a Mass,
    nor a Fixed, nor a converter to another domain is invariant under a shift of all its
    positions: its equations determine them only up to a constant."""
    root = comp
    while root._parent is not None:
        root = root._parent
    components = list(root.walk())
    parent, ports = {}, {}

    def find(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for c in components:
        for p in c._ports.values():
            if p.domain == "translational":
                parent[id(p)] = id(p)
                ports[id(p)] = p
    for c in components:
        for a, b in c._connections:
            if id(a) in ports and id(b) in ports:
                parent[find(id(a))] = find(id(b))
        if not c._children:
            own = [id(p) for p in c._ports.values() if id(p) in ports]
            for k in own[1:]:
                parent[find(own[0])] = find(k)
    mine = [id(p) for p in comp._ports.values() if id(p) in ports]
    if not mine:
        return None
    root_key = find(mine[0])
    members = [p for k, p in ports.items() if find(k) == root_key]
    owners = []
    for p in members:
        if p.owner not in owners and not p.owner._children:
            owners.append(p.owner)
    if any(_anchors(c) for c in owners) or not owners or owners[0] is not comp:
        return None
    return members, owners


class _TranslationalElement(Component):
    """Translational components without inertia: they explain a structural error of a chain of
    them that nothing anchors (see :func:`floating_chain`)."""

    def structure_advice(self, message, root_of):
        found = floating_chain(self)
        if found is None:
            return None
        members, owners = found
        names = ", ".join(c.describe() for c in owners[:8]) + (", ..." if len(owners) > 8 else "")
        flanges = ", ".join(p.full_name for p in members[:8]) + (", ..." if len(members) > 8
                                                                 else "")
        return (f"The translational chain of {names} (flanges {flanges}) has neither a Mass nor "
                f"a Fixed: its positions are determined only up to a constant, and a force on it "
                f"has no mass to accelerate. Connect a Mass to it, or hold one of its flanges "
                f"with a Fixed.")


# ---- partial classes ------------------------------------------------------------------------
class PartialTwoFlanges(_TranslationalElement):
    """Two translational flanges, ``flange_a`` and ``flange_b``: the base of the two-flange elements
    (defined in subclasses: their equations).


    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
    """

    flange_a = TransFlange("left flange")
    flange_b = TransFlange("right flange")


class PartialCompliant(PartialTwoFlanges):
    """Two flanges coupled by a force ``f`` that depends on their relative motion:
    ``s_rel = flange_b.s - flange_a.s``, ``v_rel = der(s_rel)``, ``flange_b.f = f``,
    ``flange_a.f = -f``.


    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
    """

    compliant = True  # read by gearlib.checks (friction on a massless node)
    s_rel = Variable("m", "relative position flange_b.s - flange_a.s", nominal=1e-3)
    v_rel = Variable("m/s", "relative speed der(s_rel)")
    f = Variable("N", "force transmitted (flange_b.f)")

    def equations(self):
        return [
            self.s_rel == self.flange_b.s - self.flange_a.s,
            self.v_rel == der(self.flange_b.s) - der(self.flange_a.s),
            self.flange_b.f == self.f,
            self.flange_a.f == -self.f,
        ]


class PartialOneFlangeAndSupport(_TranslationalElement):
    """A flange and an optional support; without ``use_support`` the support is the fixed frame
    (at ``s = 0``).

    Parameters:
        use_support: True: a support flange carries the reaction force. Build-time option;
            default `False`.

    Ports:
        - `flange` (TransFlange): driven flange.
        - `support` (TransSupport): housing; only with `use_support=True`; must be connected.
    """

    use_support = Option(False, "True: a support flange carries the reaction force")
    flange = TransFlange("driven flange")
    support = TransSupport("housing", required=True, condition="use_support")

    def s_support(self):
        return self.support.s if self.use_support else 0

    def support_equations(self, f_on_flange):
        """Reaction on the support (zero net force on the massless element)."""
        return [self.support.f == -f_on_flange] if self.use_support else []


class PartialForce(PartialOneFlangeAndSupport):
    """A force ``f = force()`` [N] driving the flange: ``flange.f = -f``, ``v = der(flange.s) -
    der(support.s)`` [m/s], ``supplied_power = f v`` [W] (negative where it acts as a load).

    Parameters:
        use_support: True: a support flange carries the reaction force. Build-time option;
            default `False`.

    Ports:
        - `flange` (TransFlange): driven flange.
        - `support` (TransSupport): housing; only with `use_support=True`; must be connected.
    """

    v = Variable("m/s", "speed of the flange relative to the support", nominal=10.0)
    f = Variable("N", "accelerating force on the flange (= -flange.f)")

    def force(self):
        """The driving force, an expression of ``self.v``, parameters and time."""
        raise NotImplementedError(f"{type(self).__name__} must define force()")

    def equations(self):
        return [
            self.v == der(self.flange.s) - der(self.s_support()),
            self.flange.f == -self.f,
            self.f == self.force(),
        ] + self.support_equations(-self.f)

    def supplied_power(self):
        return self.f * self.v


# ---- components -----------------------------------------------------------------------------
class Fixed(Component):
    """Flange fixed in the housing at position ``s0`` [m]: ``flange.s = s0``.

    Parameters:
        s0: Fixed position. Unit `m`; default `0.0`.

    Ports:
        - `flange` (TransFlange): fixed flange.
    """

    fixes_motion = True  # read by gearlib.checks
    s0 = Parameter(0.0, "m", "fixed position")
    flange = TransFlange("fixed flange")

    def equations(self):
        return [self.flange.s == self.s0]


class Mass(PartialTwoFlanges):
    """Sliding mass ``m`` [kg] of length ``L`` [m], its position ``s`` at its centre.

    ``flange_a.s = s - L/2``, ``flange_b.s = s + L/2``, ``v = der(s)``, ``a = der(v)``,
    ``m a = flange_a.f + flange_b.f``.

    A positive force into ``flange_a`` (a source or a mass pushing from the left) accelerates
    it in the positive direction. ``s0`` and ``v0`` fix the initial position and speed when given.
    Stores ``m v^2 / 2`` [J]. No gravity acts on it (a grade is the :class:`RoadLoad`'s).

    Parameters:
        m: Mass. Unit `kg`; required; must be positive.
        L: Length (flange_b.s - flange_a.s). Unit `m`; default `0.0`.
        s0: Initial position of the centre (fixed if given). Unit `m`; default: not given.
        v0: Initial speed (fixed if given). Unit `m/s`; default: not given.

    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
    """

    inertial = True  # read by gearlib.checks; both flanges move rigidly together
    rigid_groups = (("flange_a", "flange_b"),)
    m = Parameter(description="mass", unit="kg", positive=True)
    L = Parameter(0.0, "m", "length (flange_b.s - flange_a.s)")
    s0 = Parameter(None, "m", "initial position of the centre (fixed if given)")
    v0 = Parameter(None, "m/s", "initial speed (fixed if given)")
    s = Variable("m", "absolute position of the centre", start="s0", state=2)
    v = Variable("m/s", "absolute velocity", start="v0", state=2, nominal=10.0)
    a = Variable("m/s2", "absolute acceleration")

    def equations(self):
        return [
            self.flange_a.s == self.s - self.L / 2,
            self.flange_b.s == self.s + self.L / 2,
            self.v == der(self.s),
            self.a == der(self.v),
            self.m * self.a == self.flange_a.f + self.flange_b.f,
        ]

    def stored_energy(self):
        return 0.5 * self.m * self.v ** 2


class Spring(PartialCompliant):
    """Linear translational spring: ``f = c (s_rel - s_rel0)``.

    Stores ``c (s_rel - s_rel0)^2 / 2`` [J].

    Parameters:
        c: Spring constant. Unit `N/m`; required; must be positive.
        s_rel0: Unstretched length. Unit `m`; default `0.0`.

    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
    """

    c = Parameter(description="spring constant", unit="N/m", positive=True)
    s_rel0 = Parameter(0.0, "m", "unstretched length")

    def equations(self):
        return super().equations() + [self.f == self.c * (self.s_rel - self.s_rel0)]

    def stored_energy(self):
        return 0.5 * self.c * (self.s_rel - self.s_rel0) ** 2


class Damper(PartialCompliant, ConditionalHeatPort):
    """Linear translational damper: ``f = d v_rel``.

    Dissipates ``d v_rel^2`` [W], which with ``use_heat_port=True`` flows out of ``heat_port``
    (:class:`~gearlib.components.thermal.ConditionalHeatPort`).

    Parameters:
        d: Damping constant. Unit `N.s/m`; required; must be non-negative.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
    """

    d = Parameter(description="damping constant", unit="N.s/m", nonnegative=True)

    def equations(self):
        return super().equations() + [self.f == self.d * self.v_rel] + \
            self.heat_port_equations()

    def loss(self):
        return self.d * self.v_rel ** 2


class SpringDamper(PartialCompliant, ConditionalHeatPort):
    """Spring and damper in parallel: ``f = c (s_rel - s_rel0) + d v_rel``.

    Stores ``c (s_rel - s_rel0)^2 / 2`` [J], dissipates ``d v_rel^2`` [W] (out of ``heat_port``
    with ``use_heat_port=True``).

    Parameters:
        c: Spring constant. Unit `N/m`; required; must be positive.
        d: Damping constant. Unit `N.s/m`; default `0.0`; must be non-negative.
        s_rel0: Unstretched length. Unit `m`; default `0.0`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
    """

    c = Parameter(description="spring constant", unit="N/m", positive=True)
    d = Parameter(0.0, "N.s/m", "damping constant", nonnegative=True)
    s_rel0 = Parameter(0.0, "m", "unstretched length")

    def equations(self):
        return super().equations() + [
            self.f == self.c * (self.s_rel - self.s_rel0) + self.d * self.v_rel
        ] + self.heat_port_equations()

    def stored_energy(self):
        return 0.5 * self.c * (self.s_rel - self.s_rel0) ** 2

    def loss(self):
        return self.d * self.v_rel ** 2


# ---- sources --------------------------------------------------------------------------------
class Force(PartialOneFlangeAndSupport):
    """Force ``f`` [N] from a signal, driving the flange: ``flange.f = -f`` (and ``support.f = f``
    with ``use_support``).

    Supplies ``f (der(flange.s) - der(support.s))`` [W].

    Parameters:
        use_support: True: a support flange carries the reaction force. Build-time option;
            default `False`.

    Ports:
        - `flange` (TransFlange): driven flange.
        - `f` (RealInput, N): driving force; must be connected.
        - `support` (TransSupport): housing; only with `use_support=True`; must be connected.
    """

    f = RealInput("N", "driving force")

    def equations(self):
        return [self.flange.f == -self.f] + self.support_equations(-self.f)

    def supplied_power(self):
        return self.f * (der(self.flange.s) - der(self.s_support()))


class ConstantForce(PartialForce):
    """MSL ConstantForce: ``f = f_constant`` [N] driving the flange (``flange.f = -f``), whatever
    the speed: it accelerates in the positive direction and brakes the reverse motion.

    A negative ``f_constant`` is a load in the positive direction of motion.

    Parameters:
        f_constant: Driving force. Unit `N`; required.
        use_support: True: a support flange carries the reaction force. Build-time option;
            default `False`.

    Ports:
        - `flange` (TransFlange): driven flange.
        - `support` (TransSupport): housing; only with `use_support=True`; must be connected.
    """

    f_constant = Parameter(description="driving force", unit="N")

    def force(self):
        return self.f_constant


class QuadraticSpeedDependentForce(PartialForce):
    """MSL QuadraticSpeedDependentForce: ``f = f_nominal (v / v_nominal)^2`` with
    ``force_direction=True`` (the same direction in both directions of motion), ``f = f_nominal
    (v / v_nominal) |v / v_nominal|`` (odd in ``v``, continuously differentiable) with
    ``force_direction=False``; ``v`` relative to the support.

    With ``f_nominal < 0`` and ``force_direction=False`` it is an aerodynamic drag ``-k v |v|``,
    ``k = -f_nominal / v_nominal^2`` [N.s2/m2]. Supplies ``f v`` [W].

    Parameters:
        f_nominal: Force at v = v_nominal. Unit `N`; required.
        v_nominal: Nominal speed. Unit `m/s`; required; must be positive.
        use_support: True: a support flange carries the reaction force. Build-time option;
            default `False`.
        force_direction: True: the same force direction for both directions of motion.
            Build-time option; one of `True`, `False`; default `True`.

    Ports:
        - `flange` (TransFlange): driven flange.
        - `support` (TransSupport): housing; only with `use_support=True`; must be connected.
    """

    compliant = True  # a speed-dependent force, like a damper (read by gearlib.checks)
    f_nominal = Parameter(description="force at v = v_nominal", unit="N")
    v_nominal = Parameter(description="nominal speed", unit="m/s", positive=True)
    force_direction = Option(True, "True: the same force direction for both directions of "
                             "motion", choices=(True, False))

    def force(self):
        x = self.v / self.v_nominal
        return self.f_nominal * x * (x if self.force_direction else ca.fabs(x))


def _grade_check(value):
    if not abs(value) < math.pi / 2:
        return ("the grade is an angle in rad and must lie strictly between -pi/2 and pi/2 "
                "(a slope of p percent is atan(p / 100))")
    return None


class RoadLoad(PartialOneFlangeAndSupport, ConditionalHeatPort):
    """Driving resistance of a road vehicle, acting against its motion on the flange.

    ``F = m_vehicle g (c_r cos(grade) tanh(v / v_eps) + sin(grade)) + rho_air c_d area v |v| / 2``,
    ``flange.f = F`` (the force on the vehicle is ``-F``), ``v = der(flange.s) - der(support.s)``.

    The three terms: rolling resistance (``c_r`` times the normal load ``m g cos(grade)``), the
    downhill component of the weight (``grade > 0``: uphill in the positive direction; ``grade``
    within (-pi/2, pi/2)) and aerodynamic drag. ``v_eps`` regularises the rolling resistance's
    ``sign(v)`` at standstill: below ``|v| ~ v_eps`` it acts like a stiff viscous damper (``m g c_r
    / v_eps`` [N.s/m]) instead of a stuck/sliding friction, so a vehicle on a slope with
    ``tan(grade) < c_r`` creeps downhill at ``v ~ v_eps atanh(tan(grade) / c_r)`` rather than
    standing still. Choose ``v_eps`` well below the speeds of interest; smaller values make the
    standstill stiffer for the integrator.

    Energy: the grade term is conservative, ``stored_energy = m g sin(grade) (flange.s -
    support.s)`` [J] (the potential energy, zero at ``s = 0``); rolling resistance and drag
    dissipate ``dissipated_power = (m g c_r cos(grade) tanh(v / v_eps) + rho c_d area |v| v / 2)
    v >= 0`` [W], which with ``use_heat_port=True`` flows out of ``heat_port``
    (:class:`~gearlib.components.thermal.ConditionalHeatPort`; the grade term stays stored).

    Parameters:
        m_vehicle: Vehicle mass (for the weight). Unit `kg`; required; must be positive.
        c_r: Rolling resistance coefficient. Unit `1`; default `0.01`; must be non-negative.
        rho_air: Density of air. Unit `kg/m3`; default `1.2`; must be non-negative.
        c_d: Aerodynamic drag coefficient. Unit `1`; default `0.3`; must be non-negative.
        area: Frontal area. Unit `m2`; default `2.0`; must be non-negative.
        grade: Road inclination (positive: uphill in the positive direction). Unit `rad`;
            default `0.0`.
        g: Gravity acceleration. Unit `m/s2`; default `9.80665`; must be positive.
        v_eps: Regularisation of the rolling resistance at standstill. Unit `m/s`; default
            `0.01`; must be positive.
        use_support: True: a support flange carries the reaction force. Build-time option;
            default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange` (TransFlange): driven flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `support` (TransSupport): housing; only with `use_support=True`; must be connected.
    """

    compliant = True  # a speed-dependent force, like a damper (read by gearlib.checks)
    m_vehicle = Parameter(description="vehicle mass (for the weight)", unit="kg", positive=True)
    c_r = Parameter(0.01, "1", "rolling resistance coefficient", nonnegative=True)
    rho_air = Parameter(1.2, "kg/m3", "density of air", nonnegative=True)
    c_d = Parameter(0.3, "1", "aerodynamic drag coefficient", nonnegative=True)
    area = Parameter(2.0, "m2", "frontal area", nonnegative=True)
    grade = Parameter(0.0, "rad", "road inclination (positive: uphill in the positive direction)",
                      check=_grade_check)
    g = Parameter(G_N, "m/s2", "gravity acceleration", positive=True)
    v_eps = Parameter(0.01, "m/s", "regularisation of the rolling resistance at standstill",
                      positive=True)
    v = Variable("m/s", "speed of the flange relative to the support", nominal=10.0)
    f = Variable("N", "total driving resistance (= flange.f)")
    f_roll = Variable("N", "rolling resistance")
    f_grade = Variable("N", "downhill component of the weight")
    f_drag = Variable("N", "aerodynamic drag")

    def equations(self):
        weight = self.m_vehicle * self.g
        return [
            self.v == der(self.flange.s) - der(self.s_support()),
            self.f_roll == weight * self.c_r * ca.cos(self.grade) * ca.tanh(self.v / self.v_eps),
            self.f_grade == weight * ca.sin(self.grade),
            self.f_drag == 0.5 * self.rho_air * self.c_d * self.area * self.v * ca.fabs(self.v),
            self.f == self.f_roll + self.f_grade + self.f_drag,
            self.flange.f == self.f,
        ] + self.support_equations(self.f) + self.heat_port_equations()

    def stored_energy(self):
        return self.m_vehicle * self.g * ca.sin(self.grade) * (self.flange.s - self.s_support())

    def loss(self):
        return (self.f_roll + self.f_drag) * self.v


# ---- sensors --------------------------------------------------------------------------------
class PositionSensor(_TranslationalElement):
    """Absolute position of a flange: ``s = flange.s`` [m], ``flange.f = 0``.


    Ports:
        - `flange` (TransFlange): measured flange.
        - `s` (RealOutput, m): absolute position.
    """

    flange = TransFlange("measured flange")
    s = RealOutput("m", "absolute position")

    def equations(self):
        return [self.s == self.flange.s, self.flange.f == 0]


class SpeedSensor(_TranslationalElement):
    """Absolute velocity of a flange: ``v = der(flange.s)`` [m/s], ``flange.f = 0``.


    Ports:
        - `flange` (TransFlange): measured flange.
        - `v` (RealOutput, m/s): absolute velocity.
    """

    flange = TransFlange("measured flange")
    v = RealOutput("m/s", "absolute velocity")

    def equations(self):
        return [self.v == der(self.flange.s), self.flange.f == 0]


class ForceSensor(PartialTwoFlanges):
    """Force in a rigid cut between ``flange_a`` and ``flange_b``: ``flange_a.s = flange_b.s``,
    ``f = flange_a.f = -flange_b.f`` [N].


    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
        - `f` (RealOutput, N): cut force.
    """

    rigid_groups = (("flange_a", "flange_b"),)  # read by gearlib.checks
    f = RealOutput("N", "cut force")

    def equations(self):
        return [self.flange_a.s == self.flange_b.s, self.flange_a.f == self.f,
                self.flange_b.f == -self.f]


class PowerSensor(PartialTwoFlanges):
    """Power flowing from ``flange_a`` to ``flange_b`` through a rigid cut: ``power = flange_a.f
    der(flange_a.s)`` [W] (``flange_a.s = flange_b.s``, ``flange_b.f = -flange_a.f``).


    Ports:
        - `flange_a` (TransFlange): left flange.
        - `flange_b` (TransFlange): right flange.
        - `power` (RealOutput, W): power from flange_a to flange_b.
    """

    rigid_groups = (("flange_a", "flange_b"),)  # read by gearlib.checks
    power = RealOutput("W", "power from flange_a to flange_b")

    def equations(self):
        return [self.flange_a.s == self.flange_b.s,
                self.flange_b.f == -self.flange_a.f,
                self.power == self.flange_a.f * der(self.flange_a.s)]


# ---- rotational <-> translational -----------------------------------------------------------
class PartialElementaryRotationalToTranslational(Component):
    """A rotational flange ``flangeR`` and a translational flange ``flangeT`` with optional
    supports (MSL 4.x names): ``supportR`` with ``use_support_r``, ``supportT`` with
    ``use_support_t``; without them that side's support is the fixed frame. The supports take
    the reactions ``supportR.tau = -flangeR.tau``, ``supportT.f = -flangeT.f``.

    ``phi = flangeR.phi - supportR.phi`` [rad] and ``s = flangeT.s - supportT.s`` [m] are the
    motions relative to the supports.

    Parameters:
        use_support_r: True: a rotational support carries the reaction torque. Build-time
            option; default `False`.
        use_support_t: True: a translational support carries the reaction force. Build-time
            option; default `False`.

    Ports:
        - `flangeR` (Flange): rotational flange (shaft).
        - `flangeT` (TransFlange): translational flange (rod, vehicle).
        - `supportR` (Support): rotational housing; only with `use_support_r=True`; must be
            connected.
        - `supportT` (TransSupport): translational housing; only with `use_support_t=True`; must
            be connected.
    """

    rigid_groups = (("flangeR", "flangeT"),)  # read by gearlib.checks
    use_support_r = Option(False, "True: a rotational support carries the reaction torque")
    use_support_t = Option(False, "True: a translational support carries the reaction force")
    flangeR = Flange("rotational flange (shaft)")
    flangeT = TransFlange("translational flange (rod, vehicle)")
    supportR = Support("rotational housing", required=True, condition="use_support_r")
    supportT = TransSupport("translational housing", required=True, condition="use_support_t")

    def phi_rel(self):
        return self.flangeR.phi - (self.supportR.phi if self.use_support_r else 0)

    def s_rel(self):
        return self.flangeT.s - (self.supportT.s if self.use_support_t else 0)

    def support_equations(self):
        eqs = []
        if self.use_support_r:
            eqs.append(self.supportR.tau == -self.flangeR.tau)
        if self.use_support_t:
            eqs.append(self.supportT.f == -self.flangeT.f)
        return eqs


class IdealGearR2T(PartialElementaryRotationalToTranslational):
    """Ideal gear from rotation to translation (rack and pinion, spindle), massless and lossless.

    ``flangeR.phi - supportR.phi = ratio (flangeT.s - supportT.s)``,
    ``0 = ratio flangeR.tau + flangeT.f``.

    ``ratio = w / v`` [rad/m] (a pinion of radius r: ``1 / r``; a spindle of lead p per turn:
    ``2 pi / p``); negative reverses the direction. It neither stores nor dissipates:
    ``flangeR.tau w + flangeT.f v = 0`` with the motions relative to the supports.

    Parameters:
        ratio: Transmission ratio w / v. Unit `rad/m`; required; must be non-zero.
        use_support_r: True: a rotational support carries the reaction torque. Build-time
            option; default `False`.
        use_support_t: True: a translational support carries the reaction force. Build-time
            option; default `False`.

    Ports:
        - `flangeR` (Flange): rotational flange (shaft).
        - `flangeT` (TransFlange): translational flange (rod, vehicle).
        - `supportR` (Support): rotational housing; only with `use_support_r=True`; must be
            connected.
        - `supportT` (TransSupport): translational housing; only with `use_support_t=True`; must
            be connected.
    """

    ratio = Parameter(description="transmission ratio w / v", unit="rad/m", nonzero=True)

    def equations(self):
        return [
            self.phi_rel() == self.ratio * self.s_rel(),
            0 == self.ratio * self.flangeR.tau + self.flangeT.f,
        ] + self.support_equations()


class IdealRollingWheel(PartialElementaryRotationalToTranslational):
    """Ideal wheel rolling without slip, massless (add an Inertia on ``flangeR`` for the wheel).

    ``(flangeR.phi - supportR.phi) radius = flangeT.s - supportT.s``,
    ``0 = radius flangeT.f + flangeR.tau``.

    A driving torque ``T`` on the wheel shaft pushes the vehicle on ``flangeT`` with ``T /
    radius``. It neither stores nor dissipates.

    Parameters:
        radius: Wheel radius. Unit `m`; required; must be positive.
        use_support_r: True: a rotational support carries the reaction torque. Build-time
            option; default `False`.
        use_support_t: True: a translational support carries the reaction force. Build-time
            option; default `False`.

    Ports:
        - `flangeR` (Flange): rotational flange (shaft).
        - `flangeT` (TransFlange): translational flange (rod, vehicle).
        - `supportR` (Support): rotational housing; only with `use_support_r=True`; must be
            connected.
        - `supportT` (TransSupport): translational housing; only with `use_support_t=True`; must
            be connected.
    """

    radius = Parameter(description="wheel radius", unit="m", positive=True)

    def equations(self):
        return [
            self.phi_rel() * self.radius == self.s_rel(),
            0 == self.radius * self.flangeT.f + self.flangeR.tau,
        ] + self.support_equations()

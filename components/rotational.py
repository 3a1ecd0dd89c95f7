"""1-D rotational mechanics (Modelica.Mechanics.Rotational conventions).

Sign conventions: a flange's ``tau`` is the cut torque acting *on the component* at that flange;
``phi_rel = flange_b.phi - flange_a.phi``, ``w_rel = der(phi_rel)``; compliant elements transmit
``tau`` with ``flange_b.tau = tau`` and ``flange_a.tau = -tau``.
"""
from __future__ import annotations

from gearlib import (Component, Flange, Option, Parameter, RealInput, RealOutput, Support,
                     Variable, der)

from .thermal import ConditionalHeatPort

__all__ = ["PartialTwoFlanges", "PartialCompliant", "PartialOneFlangeAndSupport", "Fixed",
           "Inertia", "Disc", "Spring", "Damper", "SpringDamper", "IdealGear", "IdealPlanetary", "Torque",
           "ConstantTorque", "AngleSensor", "SpeedSensor", "RelSpeedSensor", "RelAngleSensor",
           "TorqueSensor", "AccSensor", "RelAccSensor", "PowerSensor", "MultiSensor"]


# ---- partial classes ------------------------------------------------------------------------
class PartialTwoFlanges(Component):
    """Two rotational flanges, ``flange_a`` and ``flange_b``: the base of the two-flange elements
    (defined in subclasses: their equations).


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
    """

    flange_a = Flange("left flange")
    flange_b = Flange("right flange")


class PartialCompliant(PartialTwoFlanges):
    """Two flanges coupled by a torque ``tau`` that depends on the relative motion.


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
    """

    compliant = True  # read by gearlib.checks (friction on a massless node)
    phi_rel = Variable("rad", "relative angle flange_b.phi - flange_a.phi", nominal=1e-3)
    w_rel = Variable("rad/s", "relative speed der(phi_rel)")
    tau = Variable("N.m", "torque transmitted (flange_b.tau)")

    def equations(self):
        return [
            self.phi_rel == self.flange_b.phi - self.flange_a.phi,
            self.w_rel == der(self.flange_b.phi) - der(self.flange_a.phi),
            self.flange_b.tau == self.tau,
            self.flange_a.tau == -self.tau,
        ]


class PartialOneFlangeAndSupport(Component):
    """A flange and an optional support; without ``use_support`` the support is the fixed frame.

    Parameters:
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    use_support = Option(False, "True: a support flange carries the reaction torque")
    flange = Flange("driven flange")
    support = Support("housing", required=True, condition="use_support")

    def phi_support(self):
        return self.support.phi if self.use_support else 0

    def support_equations(self, tau_on_flange):
        """Reaction on the support (zero net torque on the element)."""
        return [self.support.tau == -tau_on_flange] if self.use_support else []


# ---- components -----------------------------------------------------------------------------
class Fixed(Component):
    """Flange fixed in the housing at angle ``phi0``: ``flange.phi = phi0``.

    Parameters:
        phi0: Fixed angle. Unit `rad`; default `0.0`.

    Ports:
        - `flange` (Flange): fixed flange.
    """

    fixes_motion = True  # read by gearlib.checks
    phi0 = Parameter(0.0, "rad", "fixed angle")
    flange = Flange("fixed flange")

    def equations(self):
        return [self.flange.phi == self.phi0]


class Inertia(PartialTwoFlanges):
    """Rigid body with inertia ``J``: ``J der(w) = flange_a.tau + flange_b.tau``.

    ``phi0``/``w0`` [rad, rad/s] fix the initial angle and speed when given.

    Parameters:
        J: Moment of inertia. Unit `kg.m2`; required; must be positive.
        phi0: Initial angle (fixed if given). Unit `rad`; default: not given.
        w0: Initial speed (fixed if given). Unit `rad/s`; default: not given.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
    """

    inertial = True  # read by gearlib.checks; both flanges move rigidly together
    rigid_groups = (("flange_a", "flange_b"),)
    J = Parameter(description="moment of inertia", unit="kg.m2", positive=True)
    phi0 = Parameter(None, "rad", "initial angle (fixed if given)")
    w0 = Parameter(None, "rad/s", "initial speed (fixed if given)")
    phi = Variable("rad", "absolute rotation angle", start="phi0", state=2)
    w = Variable("rad/s", "absolute angular velocity", start="w0", state=2, nominal=10.0)
    a = Variable("rad/s2", "absolute angular acceleration")

    def equations(self):
        return [
            self.phi == self.flange_a.phi,
            self.phi == self.flange_b.phi,
            self.w == der(self.phi),
            self.a == der(self.w),
            self.J * self.a == self.flange_a.tau + self.flange_b.tau,
        ]

    def stored_energy(self):
        return 0.5 * self.J * self.w ** 2


class Spring(PartialCompliant):
    """Linear torsional spring: ``tau = c (phi_rel - phi_rel0)``.

    Parameters:
        c: Spring constant. Unit `N.m/rad`; required; must be positive.
        phi_rel0: Unstretched relative angle. Unit `rad`; default `0.0`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
    """

    c = Parameter(description="spring constant", unit="N.m/rad", positive=True)
    phi_rel0 = Parameter(0.0, "rad", "unstretched relative angle")

    def equations(self):
        return super().equations() + [self.tau == self.c * (self.phi_rel - self.phi_rel0)]

    def stored_energy(self):
        return 0.5 * self.c * (self.phi_rel - self.phi_rel0) ** 2


class Damper(PartialCompliant, ConditionalHeatPort):
    """Linear torsional damper: ``tau = d w_rel``; loss ``d w_rel^2`` [W] (out of
    ``heat_port`` with ``use_heat_port=True``, see
    :class:`~gearlib.components.thermal.ConditionalHeatPort`).

    Parameters:
        d: Damping constant. Unit `N.m.s/rad`; required; must be non-negative.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
    """

    d = Parameter(description="damping constant", unit="N.m.s/rad", nonnegative=True)

    def equations(self):
        return super().equations() + [self.tau == self.d * self.w_rel] + \
            self.heat_port_equations()

    def loss(self):
        return self.d * self.w_rel ** 2


class SpringDamper(PartialCompliant, ConditionalHeatPort):
    """Spring and damper in parallel: ``tau = c (phi_rel - phi_rel0) + d w_rel``; loss ``d
    w_rel^2`` [W] (out of ``heat_port`` with ``use_heat_port=True``).

    Parameters:
        c: Spring constant. Unit `N.m/rad`; required; must be positive.
        d: Damping constant. Unit `N.m.s/rad`; default `0.0`; must be non-negative.
        phi_rel0: Unstretched relative angle. Unit `rad`; default `0.0`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
    """

    c = Parameter(description="spring constant", unit="N.m/rad", positive=True)
    d = Parameter(0.0, "N.m.s/rad", "damping constant", nonnegative=True)
    phi_rel0 = Parameter(0.0, "rad", "unstretched relative angle")

    def equations(self):
        return super().equations() + [
            self.tau == self.c * (self.phi_rel - self.phi_rel0) + self.d * self.w_rel
        ] + self.heat_port_equations()

    def stored_energy(self):
        return 0.5 * self.c * (self.phi_rel - self.phi_rel0) ** 2

    def loss(self):
        return self.d * self.w_rel ** 2


class IdealGear(PartialTwoFlanges):
    """Ideal gear, ``phi_a = ratio phi_b`` (relative to the support) and
    ``0 = ratio flange_a.tau + flange_b.tau``. ``ratio = w_a / w_b``; an external mesh reverses
    the direction (negative ratio, e.g. ``-Z2/Z1``). Without ``use_support`` the reaction goes to
    the fixed frame.

    Parameters:
        ratio: Transmission ratio w_a / w_b. Unit `1`; required; must be non-zero.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    rigid_groups = (("flange_a", "flange_b"),)  # read by gearlib.checks
    ratio = Parameter(description="transmission ratio w_a / w_b", unit="1", nonzero=True)
    use_support = Option(False, "True: a support flange carries the reaction torque")
    support = Support("housing", required=True, condition="use_support")

    def equations(self):
        ps = self.support.phi if self.use_support else 0
        eqs = [
            self.flange_a.phi - ps == self.ratio * (self.flange_b.phi - ps),
            0 == self.ratio * self.flange_a.tau + self.flange_b.tau,
        ]
        if self.use_support:
            eqs.append(self.support.tau == -self.flange_a.tau - self.flange_b.tau)
        return eqs


class Disc(PartialTwoFlanges):
    """Rigid massless disc whose flange_b is turned by ``delta_phi`` [rad] against flange_a
    (MSL ``Disc``): ``flange_b.phi = flange_a.phi + delta_phi``, ``flange_a.tau + flange_b.tau
    = 0``.

    Parameters:
        delta_phi: Rotation of flange_b against flange_a. Unit `rad`; default `0.0`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
    """

    rigid_groups = (("flange_a", "flange_b"),)  # read by gearlib.checks
    delta_phi = Parameter(0.0, "rad", "rotation of flange_b against flange_a")

    def equations(self):
        return [self.flange_b.phi == self.flange_a.phi + self.delta_phi,
                self.flange_a.tau + self.flange_b.tau == 0]


class IdealPlanetary(Component):
    """Ideal planetary gear set (no inertia, elasticity or loss): a sun wheel, a ring wheel and
    planet wheels whose bearings sit in the carrier. ``ratio = z_ring / z_sun`` (e.g. 100/50).

    Kinematics (Willis): ``(1 + ratio) carrier.phi = sun.phi + ratio ring.phi``.
    Torque balance: ``ring.tau = ratio sun.tau``, ``carrier.tau = -(1 + ratio) sun.tau``.
    With the carrier held the set is a gear ``w_sun / w_ring = -ratio``; with the ring held,
    ``w_sun / w_carrier = 1 + ratio``. Inertias of the wheels are added by connecting
    :class:`Inertia` to the flanges; any member may be held by a brake or locked to another by
    a clutch.

    Parameters:
        ratio: Number of ring teeth / number of sun teeth. Unit `1`; required; must be positive.

    Ports:
        - `sun` (Flange): sun wheel; must be connected.
        - `carrier` (Flange): planet carrier; must be connected.
        - `ring` (Flange): ring wheel; must be connected.
    """

    ratio = Parameter(description="number of ring teeth / number of sun teeth", unit="1",
                      positive=True)
    # an open member carries no torque, so the whole set would transmit none: required
    sun = Flange("sun wheel", required=True)
    carrier = Flange("planet carrier", required=True)
    ring = Flange("ring wheel", required=True)

    def equations(self):
        r = self.ratio
        return [
            # kinematics
            (1 + r) * self.carrier.phi == self.sun.phi + r * self.ring.phi,
            # torque balance
            self.ring.tau == r * self.sun.tau,
            self.carrier.tau == -(1 + r) * self.sun.tau,
        ]


class Torque(PartialOneFlangeAndSupport):
    """Torque ``tau`` [N.m] from a signal, driving the flange (``flange.tau = -tau``).

    Parameters:
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `tau` (RealInput, N.m): driving torque; must be connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    tau = RealInput("N.m", "driving torque")

    def equations(self):
        return [self.flange.tau == -self.tau] + self.support_equations(-self.tau)

    def supplied_power(self):
        return self.tau * (der(self.flange.phi) - der(self.phi_support()))


class ConstantTorque(PartialOneFlangeAndSupport):
    """Constant torque ``tau_constant`` [N.m] driving the flange.

    Parameters:
        tau_constant: Driving torque. Unit `N.m`; required.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    tau_constant = Parameter(description="driving torque", unit="N.m")
    tau = Variable("N.m", "torque applied to the flange")

    def equations(self):
        return [self.tau == self.tau_constant, self.flange.tau == -self.tau] + \
            self.support_equations(-self.tau)

    def supplied_power(self):
        return self.tau * (der(self.flange.phi) - der(self.phi_support()))


# ---- sensors --------------------------------------------------------------------------------
class AngleSensor(Component):
    """Absolute angle of a flange [rad].


    Ports:
        - `flange` (Flange): measured flange.
        - `phi` (RealOutput, rad): absolute angle.
    """

    flange = Flange("measured flange")
    phi = RealOutput("rad", "absolute angle")

    def equations(self):
        return [self.phi == self.flange.phi, self.flange.tau == 0]


class SpeedSensor(Component):
    """Absolute angular velocity of a flange [rad/s].


    Ports:
        - `flange` (Flange): measured flange.
        - `w` (RealOutput, rad/s): absolute angular velocity.
    """

    flange = Flange("measured flange")
    w = RealOutput("rad/s", "absolute angular velocity")

    def equations(self):
        return [self.w == der(self.flange.phi), self.flange.tau == 0]


class RelSpeedSensor(PartialTwoFlanges):
    """Relative angular velocity ``der(flange_b.phi - flange_a.phi)`` [rad/s].


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `w_rel` (RealOutput, rad/s): relative angular velocity.
    """

    w_rel = RealOutput("rad/s", "relative angular velocity")

    def equations(self):
        return [self.w_rel == der(self.flange_b.phi) - der(self.flange_a.phi),
                self.flange_a.tau == 0, self.flange_b.tau == 0]


class RelAngleSensor(PartialTwoFlanges):
    """Relative angle ``flange_b.phi - flange_a.phi`` [rad].


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `phi_rel` (RealOutput, rad): relative angle.
    """

    phi_rel = RealOutput("rad", "relative angle")

    def equations(self):
        return [self.phi_rel == self.flange_b.phi - self.flange_a.phi,
                self.flange_a.tau == 0, self.flange_b.tau == 0]


class TorqueSensor(PartialTwoFlanges):
    """Torque in a rigid cut between ``flange_a`` and ``flange_b`` [N.m] (``tau = flange_a.tau``).


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `tau` (RealOutput, N.m): cut torque.
    """

    rigid_groups = (("flange_a", "flange_b"),)  # read by gearlib.checks
    tau = RealOutput("N.m", "cut torque")

    def equations(self):
        return [self.flange_a.phi == self.flange_b.phi, self.flange_a.tau == self.tau,
                self.flange_b.tau == -self.tau]


class AccSensor(Component):
    """Absolute angular acceleration of a flange [rad/s2]: ``w = der(flange.phi)``, ``a =
    der(w)``, ``flange.tau = 0``.


    Ports:
        - `flange` (Flange): measured flange.
        - `a` (RealOutput, rad/s2): absolute angular acceleration.
    """

    flange = Flange("measured flange")
    w = Variable("rad/s", "absolute angular velocity", nominal=10.0)
    a = RealOutput("rad/s2", "absolute angular acceleration")

    def equations(self):
        return [self.w == der(self.flange.phi), self.a == der(self.w), self.flange.tau == 0]


class RelAccSensor(PartialTwoFlanges):
    """Relative angular acceleration [rad/s2]: ``phi_rel = flange_b.phi - flange_a.phi``,
    ``w_rel = der(phi_rel)``, ``a_rel = der(w_rel)``; no torque at either flange.


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `a_rel` (RealOutput, rad/s2): relative angular acceleration.
    """

    phi_rel = Variable("rad", "relative angle", nominal=1e-3)
    w_rel = Variable("rad/s", "relative angular velocity")
    a_rel = RealOutput("rad/s2", "relative angular acceleration")

    def equations(self):
        return [self.phi_rel == self.flange_b.phi - self.flange_a.phi,
                self.w_rel == der(self.phi_rel), self.a_rel == der(self.w_rel),
                self.flange_a.tau == 0, self.flange_b.tau == 0]


class PowerSensor(PartialTwoFlanges):
    """Power flowing from ``flange_a`` to ``flange_b`` through a rigid cut [W]: ``power =
    flange_a.tau der(flange_a.phi)`` (``flange_a.phi = flange_b.phi``, ``flange_b.tau =
    -flange_a.tau``).


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `power` (RealOutput, W): power from flange_a to flange_b.
    """

    rigid_groups = (("flange_a", "flange_b"),)  # read by gearlib.checks
    power = RealOutput("W", "power from flange_a to flange_b")

    def equations(self):
        return [self.flange_a.phi == self.flange_b.phi,
                self.flange_b.tau == -self.flange_a.tau,
                self.power == self.flange_a.tau * der(self.flange_a.phi)]


class MultiSensor(PartialTwoFlanges):
    """Torque [N.m], absolute speed [rad/s] and power [W] in a rigid cut: ``tau = flange_a.tau``,
    ``w = der(flange_a.phi)``, ``power = tau w`` (power from flange_a to flange_b).


    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `tau` (RealOutput, N.m): cut torque.
        - `w` (RealOutput, rad/s): absolute angular velocity.
        - `power` (RealOutput, W): power from flange_a to flange_b.
    """

    rigid_groups = (("flange_a", "flange_b"),)  # read by gearlib.checks
    tau = RealOutput("N.m", "cut torque")
    w = RealOutput("rad/s", "absolute angular velocity")
    power = RealOutput("W", "power from flange_a to flange_b")

    def equations(self):
        return [self.flange_a.phi == self.flange_b.phi, self.flange_a.tau == self.tau,
                self.flange_b.tau == -self.tau, self.w == der(self.flange_a.phi),
                self.power == self.tau * self.w]

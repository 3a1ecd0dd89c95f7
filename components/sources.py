"""Rotational sources (Modelica.Mechanics.Rotational.Sources, MSL 4.x), one flange each.

Every source extends :class:`~gearlib.components.rotational.PartialOneFlangeAndSupport`: with
``use_support=True`` a support flange takes the reaction (``support.tau = -flange.tau``), without
it the fixed frame does. Speeds and angles are relative to the support: ``w = der(flange.phi) -
der(support.phi)`` [rad/s]. As in MSL, a torque source's ``tau`` [N.m] drives the flange
(``flange.tau = -tau``; ``tau > 0`` accelerates it in the positive direction).

Torque sources (they exchange ``supplied_power = tau w`` [W], negative where they act as a load):

- :class:`TorqueStep`: ``tau = offset_torque + (step_torque from start_time on)``;
- :class:`LinearSpeedDependentTorque`: ``tau = tau_nominal |w / w_nominal|`` (or signed);
- :class:`QuadraticSpeedDependentTorque`: ``tau = tau_nominal (w / w_nominal)^2`` (or signed);
- :class:`SignTorque`: ``tau = tau_nominal sign(w)``, regularised below ``w0``;
- :class:`EddyCurrentTorque`: the always-braking eddy-current law of
  :class:`~gearlib.components.loads.EddyCurrentBrake` with MSL's parameter names, excitation
  input and temperature dependence (it declares ``dissipated_power``, or sends its loss out of a
  heat port with ``use_heat_port=True``).

Motion sources (they impose the flange's motion and supply ``-flange.tau w`` [W], whatever
torque that takes):

- :class:`ConstantSpeed`: ``w = w_fixed``;
- :class:`Speed`: ``w`` follows the input ``w_ref``, exactly or through MSL's first-order filter;
- :class:`Position`: ``phi`` follows the input ``phi_ref``, exactly or through MSL's
  second-order Bessel filter;
- :class:`Accelerate`: ``der(w) = a_ref``.

``exact=True`` (:class:`Speed`, :class:`Position`) needs the derivatives of the input that the
driven flange needs (an inertia on it needs ``der(w_ref)``); gearlib does not differentiate a
signal, so there the input must be a constant (``Constant``) or a state of the model (an
``Integrator``'s output); otherwise the run's ``StructureError`` names the source and suggests
``exact=False``: see :class:`Speed`.
"""
from __future__ import annotations

import math
import re

import casadi as ca

from gearlib import Option, Parameter, RealInput, Variable, der, piecewise
from gearlib.errors import ParameterError

from .loads import SpeedDependentLoad, eddy_current_torque
from .rotational import PartialOneFlangeAndSupport

__all__ = ["PartialTorque", "PartialMotion", "PartialReference", "TorqueStep", "ConstantSpeed",
           "LinearSpeedDependentTorque", "QuadraticSpeedDependentTorque", "SignTorque",
           "EddyCurrentTorque", "Speed", "Position", "Accelerate"]

#: MSL Position's Bessel filter: ``a = phi_ref s^2 / (1 + (AF / w_crit) s + (BF / w_crit^2) s^2)``
BESSEL_AF, BESSEL_BF = 1.3617, 0.6180


class PartialTorque(PartialOneFlangeAndSupport):
    """A torque ``tau = torque()`` [N.m] driving the flange: ``flange.tau = -tau``, ``w =
    der(flange.phi) - der(support.phi)`` [rad/s], ``supplied_power = tau w`` [W].

    Parameters:
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    w = Variable("rad/s", "speed of the flange relative to the support", nominal=10.0)
    tau = Variable("N.m", "accelerating torque on the flange (= -flange.tau)")

    def torque(self):
        """The driving torque, an expression of ``self.w``, parameters and time."""
        raise NotImplementedError

    def equations(self):
        return [
            self.w == der(self.flange.phi) - der(self.phi_support()),
            self.flange.tau == -self.tau,
            self.tau == self.torque(),
        ] + self.support_equations(-self.tau)

    def supplied_power(self):
        return self.tau * self.w


class TorqueStep(PartialTorque):
    """MSL TorqueStep: ``tau = offset_torque`` before ``start_time``, ``offset_torque +
    step_torque`` from it on (``flange.tau = -tau``).

    A negative ``step_torque`` is a load. ``start_time`` is a time event, so the step is exact.

    Parameters:
        step_torque: Height of the torque step. Unit `N.m`; required.
        offset_torque: Torque before the step. Unit `N.m`; default `0.0`.
        start_time: Time of the step. Unit `s`; default `0.0`.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    step_torque = Parameter(description="height of the torque step", unit="N.m")
    offset_torque = Parameter(0.0, "N.m", "torque before the step")
    start_time = Parameter(0.0, "s", "time of the step")

    def torque(self):
        return self.offset_torque + piecewise([self.start_time], [0, self.step_torque])

    def time_events(self):
        return [self.start_time]


class LinearSpeedDependentTorque(PartialTorque):
    """MSL LinearSpeedDependentTorque: ``tau = tau_nominal |w / w_nominal|`` with
    ``torque_direction=True`` (the same direction in both directions of rotation), ``tau =
    tau_nominal w / w_nominal`` with ``torque_direction=False``.

    A negative ``tau_nominal`` is a load in the positive direction of rotation.

    Parameters:
        tau_nominal: Torque at w = w_nominal. Unit `N.m`; required.
        w_nominal: Nominal speed. Unit `rad/s`; required; must be positive.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        torque_direction: True: the same torque direction for both directions of rotation.
            Build-time option; one of `True`, `False`; default `True`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    compliant = True  # a speed-dependent torque, like a damper (read by gearlib.checks)
    tau_nominal = Parameter(description="torque at w = w_nominal", unit="N.m")
    w_nominal = Parameter(description="nominal speed", unit="rad/s", positive=True)
    torque_direction = Option(True, "True: the same torque direction for both directions of "
                              "rotation", choices=(True, False))

    def torque(self):
        x = self.w / self.w_nominal
        return self.tau_nominal * (ca.fabs(x) if self.torque_direction else x)


class QuadraticSpeedDependentTorque(PartialTorque):
    """MSL QuadraticSpeedDependentTorque: ``tau = tau_nominal (w / w_nominal)^2`` with
    ``torque_direction=True``, ``tau = tau_nominal (w / w_nominal) |w / w_nominal|`` (odd in ``w``,
    continuously differentiable) with ``torque_direction=False``.

    A negative ``tau_nominal`` is a load in the positive direction of rotation.

    Parameters:
        tau_nominal: Torque at w = w_nominal. Unit `N.m`; required.
        w_nominal: Nominal speed. Unit `rad/s`; required; must be positive.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        torque_direction: True: the same torque direction for both directions of rotation.
            Build-time option; one of `True`, `False`; default `True`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    compliant = True
    tau_nominal = Parameter(description="torque at w = w_nominal", unit="N.m")
    w_nominal = Parameter(description="nominal speed", unit="rad/s", positive=True)
    torque_direction = Option(True, "True: the same torque direction for both directions of "
                              "rotation", choices=(True, False))

    def torque(self):
        x = self.w / self.w_nominal
        return self.tau_nominal * x * (x if self.torque_direction else ca.fabs(x))


class SignTorque(PartialTorque):
    """MSL SignTorque: ``tau = tau_nominal sign(w)``, regularised for ``|w| < w0``.

    ``reg`` (MSL Modelica.Blocks.Types.Regularization):

    - ``"exp"`` (default): ``tau = tau_nominal (2 / (1 + exp(-w / (0.01 w0))) - 1)``, computed
      as the identical ``tau_nominal tanh(w / (0.02 w0))`` (no overflow of ``exp``);
    - ``"sine"``: ``sin(pi/2 w / w0)`` for ``|w| < w0``;
    - ``"linear"``: ``w / w0`` for ``|w| < w0``;
    - ``"cosine"``: ``sign(w) (1 - cos(pi/2 w / w0))`` for ``|w| < w0``;

    and ``sign(w)`` beyond. A negative ``tau_nominal`` is a load (Coulomb friction, for example).

    Parameters:
        tau_nominal: Torque for |w| >> w0. Unit `N.m`; required.
        w0: Regularisation below w0. Unit `rad/s`; default `0.1`; must be positive.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        reg: Regularisation of sign(w). Build-time option; one of `'exp'`, `'sine'`, `'linear'`,
            `'cosine'`; default `'exp'`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    compliant = True
    tau_nominal = Parameter(description="torque for |w| >> w0", unit="N.m")
    w0 = Parameter(0.1, "rad/s", "regularisation below w0", positive=True)
    reg = Option("exp", "regularisation of sign(w)", choices=("exp", "sine", "linear", "cosine"))

    def torque(self):
        w, w0 = self.w, self.w0
        if self.reg == "exp":
            return self.tau_nominal * ca.tanh(w / (0.02 * w0))
        inner = {"sine": ca.sin(math.pi / 2 * w / w0),
                 "linear": w / w0,
                 "cosine": ca.sign(w) * (1 - ca.cos(math.pi / 2 * w / w0))}[self.reg]
        return self.tau_nominal * ca.if_else(ca.fabs(w) >= w0, ca.sign(w), inner)


class EddyCurrentTorque(SpeedDependentLoad):
    """MSL EddyCurrentTorque: the braking torque of Kloss' equation, with MSL's sign ``tau =
    flange.tau`` (it opposes ``w``).

        tau = 2 tau_nominal e^2 x / (1 + x^2),   x = w / (w_nominal (1 + alpha (T_hp - T_ref))),
        alpha = alpha20 / (1 + alpha20 (T_ref - 293.15 K)),

    with the excitation ``e`` (the input ``excitation`` with ``use_excitation_input=True``, else
    the parameter ``constant_excitation``) and the disc temperature ``T_hp`` (``heat_port.T`` with
    ``use_heat_port=True``, else the parameter ``T``): a hotter disc has a higher resistance, which
    shifts the speed of the peak torque up. ``tau_nominal`` is the peak braking torque at
    excitation 1, reached at ``w_nominal`` at ``T_ref``; ``alpha20`` is the material's temperature
    coefficient at 20 degC (0: no temperature dependence; copper 3.92e-3). ``dissipated_power = tau
    w >= 0`` [W], or with ``use_heat_port=True`` the loss ``loss_power = tau w`` flows out of
    ``heat_port`` (:class:`~gearlib.components.thermal.ConditionalHeatPort`). The law is
    :func:`gearlib.components.loads.eddy_current_torque`, shared with
    :class:`~gearlib.components.loads.EddyCurrentBrake` (no excitation or temperature).

    Parameters:
        tau_nominal: Peak braking torque. Unit `N.m`; required; must be non-negative.
        w_nominal: Speed of the peak torque. Unit `rad/s`; required; must be positive.
        constant_excitation: Excitation without the input (1: full torque). Unit `1`; default
            `1.0`.
        T_ref: Reference temperature of w_nominal. Unit `K`; default `293.15`; must be positive.
        alpha20: Temperature coefficient of the disc material at 20 degC. Unit `1/K`; default
            `0.0`.
        T: Disc temperature without the heat port. Unit `K`; default `293.15`; must be positive.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        use_excitation_input: True: the excitation is the input 'excitation'. Build-time option;
            one of `False`, `True`; default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
        - `excitation` (RealInput, 1): excitation (1: full torque); only with
            `use_excitation_input=True`; must be connected.
    """

    tau_nominal = Parameter(description="peak braking torque", unit="N.m", nonnegative=True)
    w_nominal = Parameter(description="speed of the peak torque", unit="rad/s", positive=True)
    use_excitation_input = Option(False, "True: the excitation is the input 'excitation'",
                                  choices=(False, True))
    constant_excitation = Parameter(1.0, "1", "excitation without the input (1: full torque)")
    T_ref = Parameter(293.15, "K", "reference temperature of w_nominal", positive=True)
    alpha20 = Parameter(0.0, "1/K", "temperature coefficient of the disc material at 20 degC")
    T = Parameter(293.15, "K", "disc temperature without the heat port", positive=True)
    excitation = RealInput("1", "excitation (1: full torque)", condition="use_excitation_input")

    def disc_temperature(self):
        """``heat_port.T`` with the heat port, else the parameter ``T`` [K]."""
        return self.heat_port.T if self.use_heat_port else self.T

    def braking_torque(self, w):
        alpha = self.alpha20 / (1 + self.alpha20 * (self.T_ref - 293.15))
        w_peak = self.w_nominal * (1 + alpha * (self.disc_temperature() - self.T_ref))
        e = self.excitation if self.use_excitation_input else self.constant_excitation
        return eddy_current_torque(w, self.tau_nominal * e ** 2, w_peak)


class PartialMotion(PartialOneFlangeAndSupport):
    """A source that imposes the flange's motion relative to the support: ``phi =
    flange.phi - support.phi`` [rad]; ``tau = -flange.tau`` [N.m] is whatever torque that takes,
    and the source supplies ``tau der(phi)`` [W].

    Parameters:
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    fixes_motion = True  # the flange's motion is prescribed (read by gearlib.checks)
    phi = Variable("rad", "angle of the flange relative to the support", start="phi_start",
                   state=2)
    tau = Variable("N.m", "torque the source applies to the flange (= -flange.tau)")

    def motion_equations(self):
        return [self.phi == self.flange.phi - self.phi_support(),
                self.tau == -self.flange.tau] + self.support_equations(self.flange.tau)

    def supplied_power(self):
        return self.tau * (der(self.flange.phi) - der(self.phi_support()))


class ConstantSpeed(PartialMotion):
    """MSL ConstantSpeed: ``w = der(phi) = w_fixed`` whatever the torque.

    ``phi_start`` is the start angle, fixed if given (MSL leaves it free).

    Parameters:
        w_fixed: Fixed speed. Unit `rad/s`; required.
        phi_start: Start angle relative to the support (fixed if given). Unit `rad`; default:
            not given.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    w_fixed = Parameter(description="fixed speed", unit="rad/s")
    phi_start = Parameter(None, "rad", "start angle relative to the support (fixed if given)")
    w = Variable("rad/s", "speed relative to the support (= w_fixed)")

    def equations(self):
        return self.motion_equations() + [self.w == der(self.phi), self.w == self.w_fixed]


class PartialReference(PartialMotion):
    """A motion source that follows a reference input, exactly or through a filter (MSL
    Speed/Position).

    With ``exact=False`` the filter's critical frequency is ``w_crit = 2 pi f_crit`` [rad/s];
    ``f_crit`` is unused with ``exact=True``.

    Parameters:
        f_crit: Critical frequency of the input filter (exact=False). Unit `Hz`; default `50.0`;
            must be positive.
        phi_start: Start angle relative to the support (fixed if given). Unit `rad`; default:
            not given.
        w_start: Start speed relative to the support (fixed if given; exact=False). Unit
            `rad/s`; default: not given.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        exact: True: follow the input exactly; False: through the filter. Build-time option; one
            of `False`, `True`; default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    exact = Option(False, "True: follow the input exactly; False: through the filter",
                   choices=(False, True))
    f_crit = Parameter(50.0, "Hz", "critical frequency of the input filter (exact=False)",
                       positive=True)
    phi_start = Parameter(None, "rad", "start angle relative to the support (fixed if given)")
    w_start = Parameter(None, "rad/s", "start speed relative to the support (fixed if given; "
                        "exact=False)")
    w = Variable("rad/s", "speed relative to the support", start="w_start", state=2, nominal=10.0)
    a = Variable("rad/s2", "acceleration relative to the support (exact=False; 0 with exact)")

    def w_crit(self):
        return 2 * math.pi * self.f_crit

    def followed(self):
        """The variable that ``exact=True`` sets equal to the input (and the input's name)."""
        raise NotImplementedError

    def structure_advice(self, message, root_of):
        """With ``exact``: a high-index constraint on the state that the input drives means the
        driven flange needs the input's derivative (see gearlib.checks.advise_structure_error)."""
        if not self.exact:
            return None
        found = re.search(r"constrains the states (.*?) \(a high-index constraint\)", message)
        var, name = self.followed()
        root = root_of(var)
        if found is None or root is None or root not in found.group(1).split(", "):
            return None
        return (f"{self.describe()} has exact=True: {self.full_name}.{name} sets {root} (a state "
                f"of the flange it drives), so the model needs the time derivative of "
                f"{self.full_name}.{name}, which gearlib does not compute from a signal. Use "
                f"exact=False (the input is then filtered with f_crit), or an input that is a "
                f"constant (a Constant block) or a state of the model (an Integrator's output).")

    def exact_start_check(self, names):
        """With ``exact`` the filter states are not states: a start value for them is an error."""
        given = [n for n in names if self._params[n].given]
        if self.exact and given:
            raise ParameterError(
                f"{self.describe()}: {', '.join(given)} set with exact=True; the start value of "
                f"the filter exists only with exact=False (with exact=True the input sets the "
                f"motion): remove {', '.join(given)} or use exact=False")


class Speed(PartialReference):
    """MSL Speed: the flange's speed relative to the support follows the input ``w_ref``.

    Equations: ``phi = flange.phi - support.phi``, ``w = der(phi)``, ``tau = -flange.tau``;

    - ``exact=False`` (default): MSL's first-order filter ``w = w_ref / (1 + s / w_crit)``,
      ``a = der(w) = w_crit (w_ref - w)``, ``w_crit = 2 pi f_crit``; the step response from rest
      is ``w = w_ref (1 - exp(-w_crit t))``. MSL's initial equation ``w = w_ref`` has no
      counterpart in gearlib: the filter starts from ``w_start`` (default 0, the driven flange's
      fixed start speed where that is given): give ``w_start = w_ref(0)`` for a start at the
      reference.
    - ``exact=True``: ``w = w_ref`` (``a = 0``, a dummy as in MSL). A flange with inertia then
      needs ``der(w_ref)``, which gearlib does not compute: the input must then be a constant
      (``Constant``) or a state of the model (an ``Integrator``'s output); otherwise the run
      fails with a ``StructureError`` (a high-index constraint) that names this source and
      suggests ``exact=False``. Into a flange without inertia (a damper) any input works.

    Parameters:
        f_crit: Critical frequency of the input filter (exact=False). Unit `Hz`; default `50.0`;
            must be positive.
        phi_start: Start angle relative to the support (fixed if given). Unit `rad`; default:
            not given.
        w_start: Start speed relative to the support (fixed if given; exact=False). Unit
            `rad/s`; default: not given.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        exact: True: follow the input exactly; False: through the filter. Build-time option; one
            of `False`, `True`; default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `w_ref` (RealInput, rad/s): reference speed relative to the support; must be
            connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    w_ref = RealInput("rad/s", "reference speed relative to the support")

    def followed(self):
        return self.w, "w_ref"

    def equations(self):
        eqs = self.motion_equations() + [self.w == der(self.phi)]
        if self.exact:
            self.exact_start_check(["w_start"])
            return eqs + [self.w == self.w_ref, self.a == 0]
        return eqs + [self.a == der(self.w), self.a == self.w_crit() * (self.w_ref - self.w)]


class Position(PartialReference):
    """MSL Position: the flange's angle relative to the support follows the input ``phi_ref``.

    Equations: ``phi = flange.phi - support.phi``, ``tau = -flange.tau``;

    - ``exact=False`` (default): MSL's second-order Bessel filter ``phi = phi_ref / (1 + (af /
      w_crit) s + (bf / w_crit^2) s^2)``, ``af = 1.3617``, ``bf = 0.6180``: ``w = der(phi)``,
      ``a = der(w) = (w_crit (phi_ref - phi) - af w) w_crit / bf``. MSL's initial equation ``phi
      = phi_ref`` has no counterpart: the filter starts from ``phi_start`` and ``w_start``
      (default 0, as MSL's start of ``w``).
    - ``exact=True``: ``phi = phi_ref`` (``w = a = 0``, dummies as in MSL). A driven inertia or
      compliance (every gearlib element on a flange uses ``der(flange.phi)``) needs
      ``der(phi_ref)``: the input must be a constant or a state of the model, as for
      :class:`Speed`.

    Parameters:
        f_crit: Critical frequency of the input filter (exact=False). Unit `Hz`; default `50.0`;
            must be positive.
        phi_start: Start angle relative to the support (fixed if given). Unit `rad`; default:
            not given.
        w_start: Start speed relative to the support (fixed if given; exact=False). Unit
            `rad/s`; default: not given.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        exact: True: follow the input exactly; False: through the filter. Build-time option; one
            of `False`, `True`; default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `phi_ref` (RealInput, rad): reference angle relative to the support; must be
            connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    phi_ref = RealInput("rad", "reference angle relative to the support")

    def followed(self):
        return self.phi, "phi_ref"

    def equations(self):
        eqs = self.motion_equations()
        if self.exact:
            self.exact_start_check(["phi_start", "w_start"])
            return eqs + [self.phi == self.phi_ref, self.w == 0, self.a == 0]
        wc = self.w_crit()
        return eqs + [self.w == der(self.phi), self.a == der(self.w),
                      self.a == (wc * (self.phi_ref - self.phi) - BESSEL_AF * self.w) * wc
                      / BESSEL_BF]


class Accelerate(PartialMotion):
    """MSL Accelerate: ``a = der(w) = a_ref``, ``w = der(phi)``, ``phi = flange.phi -
    support.phi``, ``tau = -flange.tau``.

    ``phi`` and ``w`` are states starting from ``phi_start`` and ``w_start`` (fixed if given,
    otherwise 0 as in MSL unless the driven flange fixes them).

    Parameters:
        phi_start: Start angle relative to the support (fixed if given). Unit `rad`; default:
            not given.
        w_start: Start speed relative to the support (fixed if given). Unit `rad/s`; default:
            not given.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `a_ref` (RealInput, rad/s2): reference acceleration relative to the support; must be
            connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    phi_start = Parameter(None, "rad", "start angle relative to the support (fixed if given)")
    w_start = Parameter(None, "rad/s", "start speed relative to the support (fixed if given)")
    a_ref = RealInput("rad/s2", "reference acceleration relative to the support")
    w = Variable("rad/s", "speed relative to the support", start="w_start", state=2, nominal=10.0)
    a = Variable("rad/s2", "acceleration relative to the support (= a_ref)")

    def equations(self):
        return self.motion_equations() + [self.w == der(self.phi), self.a == der(self.w),
                                          self.a == self.a_ref]

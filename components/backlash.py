"""Backlash: a spring-damper whose flanges touch only outside a gap (MSL ``ElastoBacklash`` and
``ElastoBacklash2``, which differ only in the damping at the contact).

With ``phi_diff = phi_rel - phi_rel0`` and the half gap ``b_max = b / 2``, the element is in one
of three contact modes, switched by state events where ``phi_diff`` crosses ``+-b_max`` (signal
``mode``): -1 in contact backward (``phi_diff <= -b_max``), 0 in the gap, 1 in contact
forward (``phi_diff >= b_max``).

- gap: ``tau_c = 0``, ``tau = 0``;
- contact forward: ``tau_c = c (phi_diff - b_max)``, ``tau_d = d w_rel``, and the flanges only
  push: ``tau = tau_c + min(tau_c, tau_d)`` where that is positive, else 0 (the damping cannot
  pull the flanges together, and it cannot exceed the spring torque: MSL's characteristic,
  continuous at the contact, where ``tau_c = 0``);
- contact backward: the mirror image, ``tau = tau_c + max(tau_c, tau_d)`` where negative.

``b = 0`` (at build time) is a plain spring-damper, ``tau = c phi_diff + d w_rel``, without
modes. Energy: stored ``c/2 (phi_diff -+ b_max)^2`` in contact (0 in the gap); dissipated
``(tau - tau_c) w_rel >= 0``, which includes the spring energy that a flange leaving contact
faster than the spring relaxes takes with it (there MSL's ``lossPower`` reports 0 and its
energy does not balance).
"""
from __future__ import annotations

import casadi as ca

from gearlib import Invariant, Mode, ModeSet, Option, Parameter, Variable
from gearlib.errors import ParameterError

from .rotational import PartialCompliant
from .thermal import ConditionalHeatPort

__all__ = ["BACKWARD_CONTACT", "GAP", "FORWARD_CONTACT", "ElastoBacklash", "ElastoBacklash2"]

BACKWARD_CONTACT, GAP, FORWARD_CONTACT = -1, 0, 1


class ElastoBacklash(PartialCompliant, ConditionalHeatPort):
    """Backlash in series with a spring and damper (MSL ``ElastoBacklash``; the module docstring has
    the equations).

    ``b`` is the total backlash. The loss ``(tau - tau_c) w_rel`` [W] is dissipated, or with
    ``use_heat_port=True`` flows out of ``heat_port``
    (:class:`~gearlib.components.thermal.ConditionalHeatPort`). The mode is the signal ``mode``.

    Parameters:
        c: Spring constant in contact. Unit `N.m/rad`; required; must be positive.
        d: Damping constant in contact. Unit `N.m.s/rad`; default `0.0`; must be non-negative.
        b: Total backlash. Unit `rad`; default `0.0`; must be non-negative.
        phi_rel0: Unstretched relative angle. Unit `rad`; default `0.0`.
        with_gap: Whether b > 0 (decides the modes): None from b's value when the model is
            built; True/False where b is an expression (an outer parameter). Build-time option;
            one of `None`, `True`, `False`; default `None`.
        phi_nominal: Nominal angle [rad] of the contact invariants' tolerances (default b/2
            where b is a number, else 1e-3). Build-time option; default `None`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.

    Modes:
        - `-1` backward contact: `phi_diff <= -b/2`, `tau_c = c (phi_diff + b/2)`, the flanges
            only pull (`tau <= 0`).
        - `0` gap: `-b/2 <= phi_diff <= b/2`, `tau = 0`.
        - `1` forward contact: `phi_diff >= b/2`, `tau_c = c (phi_diff - b/2)`, the flanges only
            push (`tau >= 0`).
        - With `b = 0` when built the element is a plain spring-damper without modes.
    """

    c = Parameter(description="spring constant in contact", unit="N.m/rad", positive=True)
    d = Parameter(0.0, "N.m.s/rad", "damping constant in contact", nonnegative=True)
    b = Parameter(0.0, "rad", "total backlash", nonnegative=True)
    phi_rel0 = Parameter(0.0, "rad", "unstretched relative angle")
    tau_c = Variable("N.m", "spring torque")
    tau_d = Variable("N.m", "damper torque")

    with_gap = Option(None, "whether b > 0 (decides the modes): None from b's value when the "
                      "model is built; True/False where b is an expression (an outer parameter)",
                      choices=(None, True, False))

    phi_nominal = Option(None, "nominal angle [rad] of the contact invariants' tolerances "
                         "(default b/2 where b is a number, else 1e-3)")

    def _phi_nominal(self):
        if self.phi_nominal is not None:
            return float(self.phi_nominal)
        b = self._params["b"].value
        return max(b / 2, 1e-9) if isinstance(b, float) else 1e-3

    def _gapless(self):
        if self.with_gap is not None:
            return not self.with_gap
        v = self._params["b"].value
        if v is None or not isinstance(v, float):
            raise ParameterError(f"{self.describe()}: b must be a number when the model is built "
                                 f"(whether there is a gap decides the element's modes), or give "
                                 f"with_gap=True/False")
        return v == 0.0

    def check_values(self, values):
        b = values.get("b")
        if b is None:
            return
        if self._gapless() and b != 0.0:
            raise ParameterError(f"{self.describe()}: b = {b:g} rad, but the element was built "
                                 f"without a gap (b = 0: a plain spring-damper, no contact "
                                 f"modes); build the model with b > 0")
        if not self._gapless() and b == 0.0:
            raise ParameterError(f"{self.describe()}: b = 0, but the element was built with a gap "
                                 f"(contact modes, flanges that only push); build the model with "
                                 f"b = 0 for a plain spring-damper")

    def equations(self):
        eqs = super().equations() + [self.tau_d == self.d * self.w_rel]
        if self._gapless():
            phi = self.phi_rel - self.phi_rel0
            eqs += [self.tau_c == self.c * phi, self.tau == self.tau_c + self.tau_d]
        return eqs + self.heat_port_equations()

    def modes(self):
        if self._gapless():
            return None
        phi = self.phi_rel - self.phi_rel0
        half = self.b / 2
        tc, td, tau = self.tau_c, self.tau_d, self.tau
        nom = self._phi_nominal()
        push, pull = self.contact_torques(tc, td)
        return ModeSet({
            FORWARD_CONTACT: Mode("forward contact", [tc == self.c * (phi - half), tau == push],
                                  [Invariant(phi - half, "phi_diff >= b/2", nom)], [GAP]),
            GAP: Mode("gap", [tc == 0, tau == 0],
                      [Invariant(half - phi, "phi_diff <= b/2", nom),
                       Invariant(phi + half, "phi_diff >= -b/2", nom)],
                      [FORWARD_CONTACT, BACKWARD_CONTACT]),
            BACKWARD_CONTACT: Mode("backward contact", [tc == self.c * (phi + half), tau == pull],
                                   [Invariant(-half - phi, "phi_diff <= -b/2", nom)], [GAP]),
        }, start_order=[GAP, FORWARD_CONTACT, BACKWARD_CONTACT])

    def contact_torques(self, tc, td):
        """The transmitted torque in forward and in backward contact: the flanges only push,
        and the damping torque is limited to the spring torque (continuous at the contact)."""
        return (ca.if_else(tc + td <= 0, 0, tc + ca.fmin(tc, td)),
                ca.if_else(tc + td >= 0, 0, tc + ca.fmax(tc, td)))

    def stored_energy(self):
        phi = self.phi_rel - self.phi_rel0
        if self._gapless():
            return 0.5 * self.c * phi ** 2
        half = self.b / 2
        over = ca.fmax(phi - half, 0) + ca.fmin(phi + half, 0)
        return 0.5 * self.c * over ** 2

    def loss(self):
        return (self.tau - self.tau_c) * self.w_rel


class ElastoBacklash2(ElastoBacklash):
    """Backlash with the full damping in contact (MSL ``ElastoBacklash2``): as
    :class:`ElastoBacklash`, but in forward contact ``tau = tau_c + tau_d`` where that is positive
    (else 0), in backward contact where negative: the torque jumps by ``d w_rel`` when the flanges
    touch.

    Parameters:
        c: Spring constant in contact. Unit `N.m/rad`; required; must be positive.
        d: Damping constant in contact. Unit `N.m.s/rad`; default `0.0`; must be non-negative.
        b: Total backlash. Unit `rad`; default `0.0`; must be non-negative.
        phi_rel0: Unstretched relative angle. Unit `rad`; default `0.0`.
        with_gap: Whether b > 0 (decides the modes): None from b's value when the model is
            built; True/False where b is an expression (an outer parameter). Build-time option;
            one of `None`, `True`, `False`; default `None`.
        phi_nominal: Nominal angle [rad] of the contact invariants' tolerances (default b/2
            where b is a number, else 1e-3). Build-time option; default `None`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.

    Modes:
        - As `ElastoBacklash`: `-1` backward contact, `0` gap, `1` forward contact.
    """

    def contact_torques(self, tc, td):
        return (ca.if_else(tc + td <= 0, 0, tc + td), ca.if_else(tc + td >= 0, 0, tc + td))

"""Dynamometer loads: speed-dependent braking torques on one flange (optional support).

Both oppose the motion: with ``w = der(flange.phi - support.phi)`` [rad/s] and the braking
torque ``tau(w)`` (odd in ``w``), the flange carries ``flange.tau = tau`` (the torque the load
takes from the shaft) and dissipates ``tau w >= 0`` [W]; the support takes ``-tau``.

- :class:`TanhDynamometer`, paper Eq. 13: ``tau = T_set tanh(V_d w)``, an eddy-current dyno in
  constant-torque mode that fades to zero at standstill.
- :class:`EddyCurrentBrake`, MSL Rotational.Sources.EddyCurrentTorque (without temperature):
  ``tau = 2 tau_nom (w / w_nom) / (1 + (w / w_nom)^2)``, peak ``tau_nom`` at ``w = w_nom``.
"""
from __future__ import annotations

import casadi as ca

from gearlib import Parameter, Variable, der

from .rotational import PartialOneFlangeAndSupport
from .thermal import ConditionalHeatPort

__all__ = ["SpeedDependentLoad", "TanhDynamometer", "EddyCurrentBrake", "eddy_current_torque"]


def eddy_current_torque(w, tau_peak, w_peak):
    """MSL eddy-current law ``2 tau_peak x / (1 + x^2)``, ``x = w / w_peak``: odd in ``w``, peak
    ``tau_peak`` [N.m] at ``w = w_peak`` [rad/s] (shared by :class:`EddyCurrentBrake` and
    :class:`gearlib.components.sources.EddyCurrentTorque`)."""
    x = w / w_peak
    return 2 * tau_peak * x / (1 + x ** 2)


class SpeedDependentLoad(PartialOneFlangeAndSupport, ConditionalHeatPort):
    """A braking torque ``tau = braking_torque(w)`` on the flange (see module docstring); loss
    ``tau w`` [W], out of ``heat_port`` with ``use_heat_port=True``
    (:class:`~gearlib.components.thermal.ConditionalHeatPort`).

    Parameters:
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    compliant = True  # a speed-dependent torque, like a damper (read by gearlib.checks)
    w = Variable("rad/s", "flange speed relative to the support")
    tau = Variable("N.m", "braking torque (opposes w)")

    def braking_torque(self, w):
        raise NotImplementedError

    def equations(self):
        return [
            self.w == der(self.flange.phi) - der(self.phi_support()),
            self.tau == self.braking_torque(self.w),
            self.flange.tau == self.tau,
        ] + self.support_equations(self.tau) + self.heat_port_equations()

    def loss(self):
        return self.tau * self.w


class TanhDynamometer(SpeedDependentLoad):
    """Paper Eq. 13: ``tau = T_set tanh(V_d w)``; T_set [N.m] >= 0, V_d [s/rad] > 0.

    Parameters:
        T_set: Load torque setting. Unit `N.m`; required; must be non-negative.
        V_d: Tanh speed scaling (the paper's 'scaling voltage'). Unit `s/rad`; required; must be
            positive.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    T_set = Parameter(description="load torque setting", unit="N.m", nonnegative=True)
    V_d = Parameter(description="tanh speed scaling (the paper's 'scaling voltage')",
                    unit="s/rad", positive=True)

    def braking_torque(self, w):
        return self.T_set * ca.tanh(self.V_d * w)


class EddyCurrentBrake(SpeedDependentLoad):
    """MSL eddy-current torque: ``tau = 2 tau_nom (w/w_nom) / (1 + (w/w_nom)^2)``;
    tau_nom [N.m] >= 0 is the peak, reached at w_nom [rad/s] > 0.

    Parameters:
        tau_nom: Peak braking torque. Unit `N.m`; required; must be non-negative.
        w_nom: Speed of the peak torque. Unit `rad/s`; required; must be positive.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange` (Flange): driven flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.
    """

    tau_nom = Parameter(description="peak braking torque", unit="N.m", nonnegative=True)
    w_nom = Parameter(description="speed of the peak torque", unit="rad/s", positive=True)

    def braking_torque(self, w):
        return eddy_current_torque(w, self.tau_nom, self.w_nom)

"""Gear with mesh efficiency and bearing friction, stuck or rolling (MSL ``LossyGear``).

Kinematics and torques, with ``phi_a``, ``phi_b`` the flange angles relative to the support,
``w_a = der(phi_a)`` and the torque loss ``tau_loss`` (Pelchen, Schweiger and Otter 2002):

    phi_a = ratio phi_b,        0 = flange_b.tau + ratio (flange_a.tau - tau_loss).

The loss table's rows ``(w, eta_mf1, eta_mf2, tau_bf1, tau_bf2)`` give, at ``|w_a|`` (linear
interpolation, linear extrapolation beyond the last two rows), the mesh efficiency when flange_a
drives (``eta_mf1``) and when flange_b drives (``eta_mf2``), and the resultant bearing friction
torques referred to flange_a in both cases. The bearing share on flange_a is ``tau_bf_a =
(tau_bf1 - tau_bf2) / (eta_mf1 - 1 / eta_mf2)`` (``tau_bf1 / 2`` where both efficiencies are 1).
The driving side follows from ``tau_eta = flange_a.tau -+ tau_bf_a`` and the loss in the four
quadrants of (``w_a``, ``tau_eta``) is

    q1 = (1 - eta_mf1) flange_a.tau + tau_bf1      (w_a > 0, flange_a drives),
    q2 = (1 - 1/eta_mf2) flange_a.tau + tau_bf2    (w_a > 0, flange_b drives),
    q3 = (1 - eta_mf1) flange_a.tau - tau_bf1      (w_a < 0, flange_a drives),
    q4 = (1 - 1/eta_mf2) flange_a.tau - tau_bf2    (w_a < 0, flange_b drives);

``q1 = q2`` where ``tau_eta = 0``, so the loss is continuous across the change of driving side.

Modes (MSL codes): 1 rolling forward (``w_a >= 0``, ``tau_loss = q1 or q2``), -1 rolling
backward (``w_a <= 0``, ``q4 or q3``), 0 stuck (``w_a = 0``; ``tau_loss`` is the constraint
torque, and rolling starts when it leaves ``[loss_min(0-), loss_max(0+)]``, the quadrant losses
at zero speed). Where another element on the same shaft holds the rolling at zero (a stuck
bearing), the gear rolls pinned (:class:`gearlib.Pinned`): at zero speed with the zero-speed
loss, while the loss it would carry stuck is beyond it. A loss table of ``[(0, 1, 1, 0, 0)]`` is
the ideal gear, without modes.
Dissipated power ``tau_loss w_a``.
"""
from __future__ import annotations

from itertools import pairwise

import casadi as ca

from gearlib import (Component, Flange, Hold, Invariant, Mode, ModeSet, Option, Parameter,
                     Pinned, Support, Variable, der)
from gearlib.errors import ParameterError
from gearlib.symbolic import linear_table

from .rotational import PartialTwoFlanges
from .thermal import ConditionalHeatPort

__all__ = ["LossyGear", "Gearbox"]

BACKWARD, STUCK, FORWARD = -1, 0, 1
A_DRIVES, B_DRIVES = 1, -1
_IDEAL = ((0.0, 1.0, 1.0, 0.0, 0.0),)


def _bearing_a(eta1, eta2, bf1, bf2):
    """The bearing friction share on flange_a (module docstring)."""
    denom = eta1 - 1.0 / eta2
    both_ideal = ca.logic_and(ca.fabs(eta1 - 1) < 1e-15, ca.fabs(eta2 - 1) < 1e-15)
    safe = ca.if_else(both_ideal, 1.0, denom)
    return ca.if_else(both_ideal, bf1 / 2, (bf1 - bf2) / safe)


class LossyGear(PartialTwoFlanges, ConditionalHeatPort):
    """Gear with mesh efficiency and bearing friction (MSL ``LossyGear``; the module docstring has
    the equations).

    ``loss_table`` rows are ``(w [rad/s], eta_mf1, eta_mf2, tau_bf1 [N.m], tau_bf2 [N.m])``:
    speeds from 0 increasing, efficiencies in (0, 1], bearing friction torques >= 0. The loss
    ``tau_loss w_a`` [W] is dissipated, or with ``use_heat_port=True`` flows out of ``heat_port``
    (:class:`~gearlib.components.thermal.ConditionalHeatPort`). The mode is the signal ``mode``.

    Parameters:
        ratio: Transmission ratio flange_a.phi / flange_b.phi. Unit `1`; required; must be
            non-zero.
        loss_table: Rows (w, eta_mf1, eta_mf2, tau_bf1, tau_bf2). Build-time option; default
            `((0.0, 1.0, 1.0, 0.0, 0.0),)`.
        tau_nominal: Nominal torque [N.m] for event tolerances. Build-time option; default
            `1.0`.
        w_nominal: Nominal speed [rad/s] for event tolerances. Build-time option; default `1.0`.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): left flange.
        - `flange_b` (Flange): right flange.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.

    Modes:
        - `-1` backward: `w_a <= 0` (the speed of `flange_a` relative to the support), the loss
            torque at its backward value.
        - `0` stuck: the gear is held; the loss torque stays within its values at `w_a = 0+` and
            `0-`.
        - `1` forward: `w_a >= 0`, the loss torque at its forward value.
        - Pinned rolling at zero speed where another element holds the shaft, as a pinned
            clutch.
        - In each rolling direction the driving side (`flange_a` or `flange_b` drives) is a
            sub-element (`drive_pos`, `drive_neg`) with modes `1` and `-1`, so a flip of the
            power flow is a located event and the loss is linear in each mode. An ideal gear
            (efficiency 1, no bearing friction) has no modes.
    """

    ratio = Parameter(description="transmission ratio flange_a.phi / flange_b.phi", unit="1",
                      nonzero=True)
    loss_table = Option(_IDEAL, "rows (w, eta_mf1, eta_mf2, tau_bf1, tau_bf2)")
    tau_nominal = Option(1.0, "nominal torque [N.m] for event tolerances")
    w_nominal = Option(1.0, "nominal speed [rad/s] for event tolerances")
    use_support = Option(False, "True: a support flange carries the reaction torque")
    support = Support("housing", required=True, condition="use_support")
    w_a = Variable("rad/s", "speed of flange_a relative to the support")
    tau_loss = Variable("N.m", "torque loss referred to flange_a")

    def build(self):
        self._rows = self._checked_table()
        if self.ideal():
            return
        # which flange drives, for each rolling direction: sub-elements with their own modes,
        # so that a change of the driving side is a located event, not a kink in the equations
        # (a kinked loss in an implicit block stalls the solver where the side flips)
        (qp_a, qp_b, eta_p), (qm_a, qm_b, eta_m) = self._quadrants(ca.fabs(self.w_a))
        tn = float(self.tau_nominal)
        self.drive_pos = _DrivingSide(tau_nominal=tn)
        self.drive_pos.set_law(eta_p, qp_a, qp_b)
        self.drive_neg = _DrivingSide(tau_nominal=tn)
        self.drive_neg.set_law(eta_m, qm_a, qm_b)

    def _checked_table(self):
        try:
            rows = tuple(tuple(float(v) for v in row) for row in self.loss_table)
        except (TypeError, ValueError):
            rows = None
        if not rows or any(len(r) != 5 for r in rows):
            raise ParameterError(f"{self.describe()}: loss_table must be rows of five numbers "
                                 f"(w, eta_mf1, eta_mf2, tau_bf1, tau_bf2), got "
                                 f"{self.loss_table!r}")
        ws = [r[0] for r in rows]
        if ws[0] != 0.0 or any(b <= a for a, b in pairwise(ws)):
            raise ParameterError(f"{self.describe()}: loss_table speeds must start at 0 and "
                                 f"increase, got {ws}")
        if any(not (0.0 < r[k] <= 1.0) for r in rows for k in (1, 2)):
            raise ParameterError(f"{self.describe()}: loss_table efficiencies eta_mf1, eta_mf2 "
                                 f"must be in (0, 1]")
        if any(r[k] < 0 for r in rows for k in (3, 4)):
            raise ParameterError(f"{self.describe()}: loss_table bearing friction torques "
                                 f"tau_bf1, tau_bf2 must be >= 0")
        return rows

    def ideal(self):
        return self._rows == _IDEAL

    def phi_support(self):
        return self.support.phi if self.use_support else 0

    def equations(self):
        ps = self.phi_support()
        fa, fb = self.flange_a, self.flange_b
        eqs = [
            fa.phi - ps == self.ratio * (fb.phi - ps),
            self.w_a == der(fa.phi) - der(ps),
            0 == fb.tau + self.ratio * (fa.tau - self.tau_loss),
        ]
        if self.use_support:
            eqs.append(self.support.tau == -fa.tau - fb.tau)
        if self.ideal():
            eqs.append(self.tau_loss == 0)
        return eqs + self.heat_port_equations()

    def _quadrants(self, w):
        """At the speed magnitude ``w``: for rolling forward ``(q1, q2, tau_eta)`` (the loss
        where flange_a drives, where flange_b drives, and ``tau_eta = flange_a.tau - tau_bf_a``
        whose sign says which), for rolling backward ``(q4, q3, flange_a.tau + tau_bf_a)``."""
        rows, tau_a = self._rows, self.flange_a.tau
        ws = [r[0] for r in rows]
        eta1, eta2, bf1, bf2 = (linear_table(ws, [r[k] for r in rows], w)
                                for k in (1, 2, 3, 4))
        bf_a = _bearing_a(eta1, eta2, bf1, bf2)
        q1 = (1 - eta1) * tau_a + bf1
        q2 = (1 - 1 / eta2) * tau_a + bf2
        q3 = (1 - eta1) * tau_a - bf1
        q4 = (1 - 1 / eta2) * tau_a - bf2
        return (q1, q2, tau_a - bf_a), (q4, q3, tau_a + bf_a)

    def _losses(self, w):
        """Loss for rolling forward and backward at the speed magnitude ``w`` (the driving side
        chosen by the sign of ``tau_eta``), for the invariants at zero speed."""
        (q1, q2, eta_p), (q4, q3, eta_m) = self._quadrants(w)
        return ca.if_else(eta_p >= 0, q1, q2), ca.if_else(eta_m >= 0, q4, q3)

    def modes(self):
        if self.ideal():
            return None
        w, loss = self.w_a, self.tau_loss
        wn, tn = float(self.w_nominal), float(self.tau_nominal)
        fwd_max, bwd_min = self.drive_pos.q, self.drive_neg.q
        max_0, min_0 = self._losses(ca.SX(0))
        ps = self.phi_support()
        # pinned (the rolling held at zero by another element, a stuck bearing on the same
        # shaft): rolls at zero speed while the loss it would carry stuck is beyond the
        # zero-speed loss in the rolling direction
        over = Pinned(STUCK, Invariant(loss - max_0, "pinned: stuck tau_loss >= loss at 0+", tn))
        under = Pinned(STUCK, Invariant(min_0 - loss, "pinned: stuck tau_loss <= loss at 0-", tn))
        return ModeSet({
            FORWARD: Mode("forward", [loss == fwd_max],
                          [Invariant(w, "w_a >= 0", wn, strict=True)], [STUCK, BACKWARD],
                          pinned=over),
            BACKWARD: Mode("backward", [loss == bwd_min],
                           [Invariant(-w, "w_a <= 0", wn, strict=True)], [STUCK, FORWARD],
                           pinned=under),
            STUCK: Mode("stuck", [Hold(self.flange_a.phi - ps, "phi_lock", reaction=loss,
                                       capacity=self._capacity())],
                        [Invariant(max_0 - loss, "tau_loss <= loss at w_a = 0+", tn),
                         Invariant(loss - min_0, "tau_loss >= loss at w_a = 0-", tn)],
                        [FORWARD, BACKWARD]),
        }, start_order=[STUCK, FORWARD, BACKWARD])

    def _capacity(self):
        """The loss the gear can carry stuck at the nominal torque, ``(1 - eta_mf1(0))
        tau_nominal + tau_bf1(0)``: its weight when a loop of stuck elements shares a torque
        (:class:`gearlib.Hold`), a constant so that the share stays linear."""
        _, eta1, _, bf1, _ = self._rows[0]
        tn = float(self.tau_nominal)
        return max((1 - eta1) * tn + bf1, 1e-12 * tn)

    def loss(self):
        return self.tau_loss * self.w_a


class _DrivingSide(Component):
    """Which flange of a :class:`LossyGear` drives, in one rolling direction (internal): the
    loss ``q`` is ``q_a`` (flange_a drives) while ``tau_eta >= 0``, ``q_b`` while ``tau_eta <=
    0``; both are equal where ``tau_eta = 0``, so the switch is continuous. Modes 1 (flange_a
    drives), -1 (flange_b drives)."""

    tau_nominal = Option(1.0, "nominal torque [N.m] for event tolerances")
    q = Variable("N.m", "torque loss for this rolling direction")

    def set_law(self, tau_eta, q_a, q_b):
        """The gear's expressions (set by the gear when it builds this element)."""
        self.__dict__["_law"] = (tau_eta, q_a, q_b)

    def modes(self):
        tau_eta, q_a, q_b = self._law
        tn = float(self.tau_nominal)
        return ModeSet({
            A_DRIVES: Mode("flange_a drives", [self.q == q_a],
                           [Invariant(tau_eta, "tau_eta >= 0", tn)], [B_DRIVES]),
            B_DRIVES: Mode("flange_b drives", [self.q == q_b],
                           [Invariant(-tau_eta, "tau_eta <= 0", tn)], [A_DRIVES]),
        }, start_order=[A_DRIVES, B_DRIVES])


class Gearbox(Component):
    """A realistic gearbox (MSL ``Gearbox``): a :class:`LossyGear` (mesh efficiency and bearing
    friction, stuck or rolling) in series with an
    :class:`~gearlib.components.backlash.ElastoBacklash` (the teeth's elasticity, damping and
    backlash) on the output side.

    ``ratio = flange_a.phi / flange_b.phi`` of the gear; ``b`` is the total backlash. The children
    ``lossy_gear`` and ``elasto_backlash`` carry the modes.

    Parameters:
        ratio: Transmission ratio flange_a.phi / flange_b.phi. Unit `1`; required; must be
            non-zero.
        c: Gear elasticity (spring constant). Unit `N.m/rad`; required; must be positive.
        d: Gear damping. Unit `N.m.s/rad`; default `0.0`; must be non-negative.
        b: Total backlash. Unit `rad`; default `0.0`; must be non-negative.
        loss_table: Rows (w, eta_mf1, eta_mf2, tau_bf1, tau_bf2). Build-time option; default
            `((0.0, 1.0, 1.0, 0.0, 0.0),)`.
        tau_nominal: Nominal torque [N.m] for event tolerances. Build-time option; default
            `1.0`.
        w_nominal: Nominal speed [rad/s] for event tolerances. Build-time option; default `1.0`.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.

    Ports:
        - `flange_a` (Flange): input flange.
        - `flange_b` (Flange): output flange.
        - `support` (Support): housing; only with `use_support=True`; must be connected.

    Modes:
        - Those of its children: `lossy_gear.mode` (`-1`, `0`, `1`, as `LossyGear`) and
            `elasto_backlash.mode` (`-1`, `0`, `1`, as `ElastoBacklash`).
    """

    ratio = Parameter(description="transmission ratio flange_a.phi / flange_b.phi", unit="1",
                      nonzero=True)
    c = Parameter(description="gear elasticity (spring constant)", unit="N.m/rad", positive=True)
    d = Parameter(0.0, "N.m.s/rad", "gear damping", nonnegative=True)
    b = Parameter(0.0, "rad", "total backlash", nonnegative=True)
    loss_table = Option(_IDEAL, "rows (w, eta_mf1, eta_mf2, tau_bf1, tau_bf2)")
    tau_nominal = Option(1.0, "nominal torque [N.m] for event tolerances")
    w_nominal = Option(1.0, "nominal speed [rad/s] for event tolerances")
    use_support = Option(False, "True: a support flange carries the reaction torque")
    flange_a = Flange("input flange")
    flange_b = Flange("output flange")
    support = Support("housing", required=True, condition="use_support")

    def build(self):
        from .backlash import ElastoBacklash
        from .rotational import Fixed
        self.lossy_gear = LossyGear(ratio=self.ratio, loss_table=self.loss_table,
                                    tau_nominal=self.tau_nominal, w_nominal=self.w_nominal,
                                    use_support=True)
        b = self._params["b"].value
        if not isinstance(b, float):
            raise ParameterError(f"{self.describe()}: b must be a number when the model is built "
                                 f"(whether there is a gap decides the backlash's modes)")
        self.elasto_backlash = ElastoBacklash(c=self.c, d=self.d, b=self.b, with_gap=b > 0,
                                              phi_nominal=max(b / 2, 1e-9))
        self.connect(self.flange_a, self.lossy_gear.flange_a)
        self.connect(self.lossy_gear.flange_b, self.elasto_backlash.flange_a)
        self.connect(self.elasto_backlash.flange_b, self.flange_b)
        if self.use_support:
            self.connect(self.lossy_gear.support, self.support)
        else:
            self.housing = Fixed()
            self.connect(self.lossy_gear.support, self.housing.flange)

"""Stick-slip friction elements: Clutch, Brake, OneWayClutch (a freewheel in parallel with a
clutch: only forward sliding and stuck, see :class:`OneWayClutch`).

True stick-slip with discrete modes (MSL codes): -1 sliding backward, 0 stuck, 1 sliding forward,
2 free. While stuck, the element is a rigid constraint (``Hold`` of the slip angle): the
flattener merges both sides into one state and computes the transmitted torque from the reduced
equations. Invariants (conditions that must stay true in a mode):

- forward: ``w_rel >= 0``, ``fn > 0``; backward: ``w_rel <= 0``, ``fn > 0``;
- stuck: ``|tau| <= tau0_max = peak mu(0) cgeo fn``, ``fn >= 0``; free: ``fn <= 0`` (MSL's
  ``free = fn <= 0``: a force that comes to rest at zero frees a sliding element at once, a
  stuck one when it is loaded);
- pinned (forward or backward in a combination whose other constraints hold the slip at zero,
  e.g. a clutch of a loop across gears that another stuck clutch holds): the slip sign is waived
  (``gearlib.component.Pinned``) and ``tau_s >= tau0_max`` (forward) or ``tau_s <= -tau0_max``
  (backward) holds instead, ``tau_s`` the torque the element would carry stuck; it slides at
  ``tau = +-cgeo fn mu(0)`` with zero slip.

Sliding torque ``tau = cgeo fn mu(|w_rel|) sign(w_rel)`` with, for ``w >= 0``:

- Stribeck (paper Eq. 15): ``mu(w) = mu_k + (mu_s - mu_k) exp(-(w / w_stb)^delta)``
  (``mu_s = mu_k`` gives Coulomb friction);
- or an MSL-style table ``mu_table = [(w0, mu0), (w1, mu1), ...]`` (linear, held beyond the ends).

Geometry: ``cgeo`` [m] directly (MSL), or the multi-disk form of the paper's Eq. 14,
``cgeo = n_disks * 4 (r_outer^3 - r_inner^3) / (3 (r_outer^2 - r_inner^2))``.
Normal force: ``fn = fn_max * f_normalized`` (MSL) or, with ``normal_force="absolute"``, the
input ``fn_in`` in newtons.
"""
from __future__ import annotations

import warnings
from itertools import pairwise

import casadi as ca

from gearlib import (Flange, Hold, Invariant, Mode, ModeSet, Option, Parameter,
                     Pinned, RealInput, Support, Variable, der)
from gearlib.errors import ParameterError
from gearlib.symbolic import linear_table

from .thermal import ConditionalHeatPort

__all__ = ["BACKWARD", "STUCK", "FORWARD", "FREE", "multidisk_cgeo", "FrictionElement", "Clutch",
           "Brake", "OneWayClutch", "BearingFriction"]

BACKWARD, STUCK, FORWARD, FREE = -1, 0, 1, 2


def multidisk_cgeo(n_disks, r_outer, r_inner):
    """Effective friction radius times surfaces of a multi-disk pack (paper Eq. 14) [m]."""
    return n_disks * 4.0 * (r_outer ** 3 - r_inner ** 3) / (3.0 * (r_outer ** 2 - r_inner ** 2))


class FrictionElement(ConditionalHeatPort):
    """Shared state machine of clutches and brakes (see module docstring).

    Subclasses define the slip angle and speed (``slip_angle()``/``w_slip`` equations) and how
    the friction torque ``tau`` acts on their flanges. Loss power ``tau w_rel`` [W] (>= 0 in
    every mode; 0 stuck); with ``use_heat_port=True`` it leaves through ``heat_port``
    (:class:`gearlib.components.thermal.ConditionalHeatPort`).

    Parameters:
        mu_k: Kinetic friction coefficient (at large slip). Unit `1`; required; must be
            non-negative.
        mu_s: Friction coefficient at zero slip (default mu_k). Unit `1`; default: not given;
            must be non-negative.
        w_stb: Stribeck velocity. Unit `rad/s`; default `1.0`; must be positive.
        delta: Stribeck exponent. Unit `1`; default `1.0`; must be positive.
        peak: Static (breakaway) torque / sliding torque at zero slip. Unit `1`; default `1.0`.
        cgeo: Geometry constant: torque = cgeo * mu * fn. Unit `m`; default: not given; must be
            positive.
        n_disks: Number of friction disks (Eq. 14). Unit `1`; default: not given; must be
            positive.
        r_outer: Outer disk radius (Eq. 14). Unit `m`; default: not given; must be positive.
        r_inner: Inner disk radius (Eq. 14). Unit `m`; default: not given; must be non-negative.
        fn_max: Maximum normal force (scales f_normalized; nominal force). Unit `N`; default
            `1.0`; must be non-negative.
        mu_table: [(w, mu), ...] friction table for w >= 0 (replaces the Stribeck law).
            Build-time option; default `None`.
        normal_force: 'normalized': fn = fn_max * f_normalized; 'absolute': fn = fn_in [N].
            Build-time option; one of `'normalized'`, `'absolute'`; default `'normalized'`.
        w_nominal: Nominal slip speed [rad/s] for event tolerances. Build-time option; default
            `1.0`.
        start_mode: Mode to start in (default: found from the initial state). Build-time option;
            default `None`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `f_normalized` (RealInput, 1): normalized normal force (0..1); only with
            `normal_force='normalized'`; must be connected.
        - `fn_in` (RealInput, N): normal force; only with `normal_force='absolute'`; must be
            connected.

    Modes:
        - `-1` backward: sliding with `w_rel < 0`, `tau = -cgeo fn mu(-w_rel)`, while `w_rel <=
            0` and `fn > 0`.
        - `0` stuck: the slip angle is held (a rigid constraint, like a gear), the torque
            follows from the rest of the model, while `|tau| <= tau0_max = peak mu(0) cgeo fn`
            and `fn >= 0`.
        - `1` forward: sliding with `w_rel > 0`, `tau = cgeo fn mu(w_rel)`, while `w_rel >= 0`
            and `fn > 0`.
        - `2` free: no normal force, `tau = 0`, while `fn <= 0`.
        - Pinned sliding: forward or backward where other stuck elements hold the slip at zero
            (a loop across gears); the element slides at `tau = +-cgeo fn mu(0)` with zero slip
            while the torque it would carry stuck exceeds `tau0_max`.
    """

    mu_k = Parameter(description="kinetic friction coefficient (at large slip)", nonnegative=True)
    mu_s = Parameter(None, "1", "friction coefficient at zero slip (default mu_k)", nonnegative=True)
    w_stb = Parameter(1.0, "rad/s", "Stribeck velocity", positive=True)
    delta = Parameter(1.0, "1", "Stribeck exponent", positive=True)
    peak = Parameter(1.0, "1", "static (breakaway) torque / sliding torque at zero slip",
                     check=lambda v: None if v >= 1 else "must be >= 1 (a smaller breakaway torque "
                                                          "than the sliding torque at zero slip chatters)")
    mu_table = Option(None, "[(w, mu), ...] friction table for w >= 0 (replaces the Stribeck law)")
    cgeo = Parameter(None, "m", "geometry constant: torque = cgeo * mu * fn", positive=True)
    n_disks = Parameter(None, "1", "number of friction disks (Eq. 14)", positive=True)
    r_outer = Parameter(None, "m", "outer disk radius (Eq. 14)", positive=True)
    r_inner = Parameter(None, "m", "inner disk radius (Eq. 14)", nonnegative=True)
    fn_max = Parameter(1.0, "N", "maximum normal force (scales f_normalized; nominal force)",
                       nonnegative=True)
    normal_force = Option("normalized", "'normalized': fn = fn_max * f_normalized; "
                          "'absolute': fn = fn_in [N]", choices=("normalized", "absolute"))
    w_nominal = Option(1.0, "nominal slip speed [rad/s] for event tolerances")
    start_mode = Option(None, "mode to start in (default: found from the initial state)")

    f_normalized = RealInput("1", "normalized normal force (0..1)",
                             condition=lambda o: o["normal_force"] == "normalized")
    fn_in = RealInput("N", "normal force", condition=lambda o: o["normal_force"] == "absolute")

    w_rel = Variable("rad/s", "slip speed (clutch: flange_b.w - flange_a.w; brake: flange speed "
                              "relative to the support)")
    tau = Variable("N.m", "friction torque, of the sign of w_rel in sliding (it opposes the "
                          "slip); clutch: flange_b.tau = tau")
    fn = Variable("N", "normal force")
    tau0_max = Variable("N.m", "static (breakaway) torque capacity")

    def __init__(self, name=None, **kw):
        super().__init__(name, **kw)
        P = self._params
        have_cgeo = P["cgeo"].given
        have_disks = all(P[k].given for k in ("n_disks", "r_outer", "r_inner"))
        if have_cgeo == have_disks:
            raise ParameterError(f"{self.describe()}: give either cgeo or all of n_disks, r_outer, "
                                 f"r_inner (multi-disk geometry, Eq. 14)")
        if have_disks:
            ro, ri = P["r_outer"].value, P["r_inner"].value
            if isinstance(ro, float) and isinstance(ri, float) and not ri < ro:
                raise ParameterError(f"{self.describe()}: r_inner = {ri:g} m must be smaller than "
                                     f"r_outer = {ro:g} m")
        mk, ms = P["mu_k"].value, P["mu_s"].value
        if isinstance(mk, float) and isinstance(ms, float) and ms < mk:
            warnings.warn(f"{self.describe()}: mu_s = {ms:g} < mu_k = {mk:g}: friction rises with "
                          f"slip speed (no Stribeck drop); is that intended?", stacklevel=2)
        tab = self.mu_table
        if tab is not None:
            ws = [float(w) for w, _ in tab]
            if not tab or ws[0] != 0.0 or any(b <= a for a, b in pairwise(ws)):
                raise ParameterError(f"{self.describe()}: mu_table must start at w = 0 with "
                                     f"increasing speeds, got {tab}")
            if any(float(m) < 0 for _, m in tab):
                raise ParameterError(f"{self.describe()}: mu_table has a negative coefficient")

    def unused_parameters(self):
        P, out = self._params, {}
        if P["cgeo"].given:
            out.update(dict.fromkeys(("n_disks", "r_outer", "r_inner"), "the geometry is cgeo; "
                                     "build the element with n_disks, r_outer, r_inner instead"))
        else:
            out["cgeo"] = ("the geometry comes from n_disks, r_outer, r_inner (Eq. 14); set "
                           "those, or build the element with cgeo")
        if self.mu_table is not None:
            out.update(dict.fromkeys(("mu_k", "mu_s", "w_stb", "delta"),
                                     "the friction table mu_table replaces the Stribeck law"))
        elif not P["mu_s"].given:
            out.update(dict.fromkeys(("mu_s", "w_stb", "delta"),
                                     "built without mu_s, the friction is Coulomb's (mu_k); "
                                     "build the element with mu_s for the Stribeck law"))
        if self.normal_force == "absolute":
            out["fn_max"] = ("the normal force is the input fn_in; fn_max only scales the event "
                             "tolerances, fixed when the model is built")
        return out

    # ---- friction law -----------------------------------------------------------------------
    def geometry(self):
        if self._params["cgeo"].given:
            return self.cgeo
        return multidisk_cgeo(self.n_disks, self.r_outer, self.r_inner)

    def mu(self, w):
        """Friction coefficient for a slip speed ``w >= 0``."""
        tab = self.mu_table
        if tab is not None:
            return linear_table([float(a) for a, _ in tab], [float(b) for _, b in tab],
                                ca.fmax(w, 0), extrapolate=False)
        if not self._params["mu_s"].given:
            return self.mu_k + 0 * w
        # max(): robust just outside the mode's domain (before an event is located); a tiny
        # positive floor keeps d/d(delta) of w^delta finite at zero slip (log 0 * 0 = NaN)
        w = ca.fmax(w, 1e-300)
        return self.mu_k + (self.mu_s - self.mu_k) * ca.exp(-(w / self.w_stb) ** self.delta)

    def mu0(self):
        tab = self.mu_table
        if tab is not None:
            return ca.SX(float(tab[0][1]))
        return self.mu_s if self._params["mu_s"].given else self.mu_k

    def _nominal(self, *names):
        try:
            v = 1.0
            for n in names:
                p = self._params[n]
                v *= float(p.value) if isinstance(p.value, float) else 1.0
            return max(abs(v), 1e-12)
        except (TypeError, ValueError):
            return 1.0

    def normal_force_equation(self):
        if self.normal_force == "normalized":
            return self.fn == self.fn_max * self.f_normalized
        return self.fn == self.fn_in

    def friction_equations(self):
        return [self.normal_force_equation(),
                self.tau0_max == self.peak * self.mu0() * self.geometry() * self.fn
                ] + self.heat_port_equations()

    def modes(self):
        w, tau, fn = self.w_rel, self.tau, self.fn
        g = self.geometry()
        wn = float(self.w_nominal)
        fnom = self._nominal("fn_max") if self._params["fn_max"].value else 1.0
        tnom = max(fnom * self._nominal("mu_k") * (self._nominal("cgeo") if self._params["cgeo"].given
                                                   else self._nominal("r_outer", "n_disks")), 1e-9)
        # sliding only while pressed: at fn = 0 a sliding element is free (MSL: free = fn <=
        # 0), also when the force comes to rest at zero (the end of a release ramp); a stuck
        # one stays stuck at fn = 0 until it is loaded (it carries nothing either way, and an
        # element with an open flange can only be stuck)
        fn_ok = Invariant(fn, "fn > 0", fnom, strict=True, slip=False)
        fn_stuck = Invariant(fn, "fn >= 0", fnom)
        # pinned (slip held at zero by the other constraints): slides while the torque it would
        # carry stuck is beyond its capacity in the sliding direction
        over = Pinned(STUCK, Invariant(tau - self.tau0_max, "pinned: stuck tau >= tau0_max", tnom))
        under = Pinned(STUCK, Invariant(-self.tau0_max - tau, "pinned: stuck tau <= -tau0_max",
                                        tnom))
        return ModeSet({
            FORWARD: Mode("forward", [tau == g * fn * self.mu(w)],
                          [Invariant(w, "w_rel >= 0", wn, strict=True), fn_ok], [STUCK, BACKWARD, FREE],
                          pinned=over),
            BACKWARD: Mode("backward", [tau == -g * fn * self.mu(-w)],
                           [Invariant(-w, "w_rel <= 0", wn, strict=True), fn_ok], [STUCK, FORWARD, FREE],
                           pinned=under),
            STUCK: Mode("stuck", [Hold(self.slip_angle(), "phi_lock", reaction=tau,
                                       capacity=ca.fmax(self.tau0_max, 1e-12 * tnom))],
                        [Invariant(self.tau0_max - tau, "tau <= tau0_max", tnom),
                         Invariant(self.tau0_max + tau, "tau >= -tau0_max", tnom), fn_stuck],
                        [FORWARD, BACKWARD, FREE]),
            FREE: Mode("free", [tau == 0], [Invariant(-fn, "fn <= 0", fnom)],
                       [FORWARD, BACKWARD, STUCK]),
        }, start_order=([self.start_mode] if self.start_mode is not None else [])
            + [m for m in (FREE, FORWARD, BACKWARD, STUCK) if m != self.start_mode])

    def loss(self):
        return self.tau * self.w_rel

    def slip_angle(self):
        raise NotImplementedError


class Clutch(FrictionElement):
    """Friction clutch between two flanges (``w_rel = der(flange_b.phi - flange_a.phi)``,
    ``flange_b.tau = tau``, ``flange_a.tau = -tau``).

    Parameters:
        mu_k: Kinetic friction coefficient (at large slip). Unit `1`; required; must be
            non-negative.
        mu_s: Friction coefficient at zero slip (default mu_k). Unit `1`; default: not given;
            must be non-negative.
        w_stb: Stribeck velocity. Unit `rad/s`; default `1.0`; must be positive.
        delta: Stribeck exponent. Unit `1`; default `1.0`; must be positive.
        peak: Static (breakaway) torque / sliding torque at zero slip. Unit `1`; default `1.0`.
        cgeo: Geometry constant: torque = cgeo * mu * fn. Unit `m`; default: not given; must be
            positive.
        n_disks: Number of friction disks (Eq. 14). Unit `1`; default: not given; must be
            positive.
        r_outer: Outer disk radius (Eq. 14). Unit `m`; default: not given; must be positive.
        r_inner: Inner disk radius (Eq. 14). Unit `m`; default: not given; must be non-negative.
        fn_max: Maximum normal force (scales f_normalized; nominal force). Unit `N`; default
            `1.0`; must be non-negative.
        mu_table: [(w, mu), ...] friction table for w >= 0 (replaces the Stribeck law).
            Build-time option; default `None`.
        normal_force: 'normalized': fn = fn_max * f_normalized; 'absolute': fn = fn_in [N].
            Build-time option; one of `'normalized'`, `'absolute'`; default `'normalized'`.
        w_nominal: Nominal slip speed [rad/s] for event tolerances. Build-time option; default
            `1.0`.
        start_mode: Mode to start in (default: found from the initial state). Build-time option;
            default `None`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): driving side.
        - `flange_b` (Flange): driven side.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `f_normalized` (RealInput, 1): normalized normal force (0..1); only with
            `normal_force='normalized'`; must be connected.
        - `fn_in` (RealInput, N): normal force; only with `normal_force='absolute'`; must be
            connected.

    Modes:
        - `-1` backward: sliding with `w_rel < 0`, `tau = -cgeo fn mu(-w_rel)`, while `w_rel <=
            0` and `fn > 0`.
        - `0` stuck: the slip angle is held (a rigid constraint, like a gear), the torque
            follows from the rest of the model, while `|tau| <= tau0_max = peak mu(0) cgeo fn`
            and `fn >= 0`.
        - `1` forward: sliding with `w_rel > 0`, `tau = cgeo fn mu(w_rel)`, while `w_rel >= 0`
            and `fn > 0`.
        - `2` free: no normal force, `tau = 0`, while `fn <= 0`.
        - Pinned sliding: forward or backward where other stuck elements hold the slip at zero
            (a loop across gears); the element slides at `tau = +-cgeo fn mu(0)` with zero slip
            while the torque it would carry stuck exceeds `tau0_max`.
    """

    slip_flanges = ("flange_a", "flange_b")  # read by gearlib.checks
    flange_a = Flange("driving side")
    flange_b = Flange("driven side")
    phi_rel = Variable("rad", "relative angle flange_b.phi - flange_a.phi", nominal=1e-3)

    def slip_angle(self):
        return self.flange_b.phi - self.flange_a.phi

    def equations(self):
        return [
            self.phi_rel == self.flange_b.phi - self.flange_a.phi,
            self.w_rel == der(self.flange_b.phi) - der(self.flange_a.phi),
            self.flange_b.tau == self.tau,
            self.flange_a.tau == -self.tau,
        ] + self.friction_equations()


class Brake(FrictionElement):
    """Brake: ``flange_a`` and ``flange_b`` are rigidly joined and rub against the support
    (fixed frame without ``use_support``); ``w_rel`` is their speed relative to the support and
    ``flange_a.tau + flange_b.tau = tau``.

    Parameters:
        mu_k: Kinetic friction coefficient (at large slip). Unit `1`; required; must be
            non-negative.
        mu_s: Friction coefficient at zero slip (default mu_k). Unit `1`; default: not given;
            must be non-negative.
        w_stb: Stribeck velocity. Unit `rad/s`; default `1.0`; must be positive.
        delta: Stribeck exponent. Unit `1`; default `1.0`; must be positive.
        peak: Static (breakaway) torque / sliding torque at zero slip. Unit `1`; default `1.0`.
        cgeo: Geometry constant: torque = cgeo * mu * fn. Unit `m`; default: not given; must be
            positive.
        n_disks: Number of friction disks (Eq. 14). Unit `1`; default: not given; must be
            positive.
        r_outer: Outer disk radius (Eq. 14). Unit `m`; default: not given; must be positive.
        r_inner: Inner disk radius (Eq. 14). Unit `m`; default: not given; must be non-negative.
        fn_max: Maximum normal force (scales f_normalized; nominal force). Unit `N`; default
            `1.0`; must be non-negative.
        mu_table: [(w, mu), ...] friction table for w >= 0 (replaces the Stribeck law).
            Build-time option; default `None`.
        normal_force: 'normalized': fn = fn_max * f_normalized; 'absolute': fn = fn_in [N].
            Build-time option; one of `'normalized'`, `'absolute'`; default `'normalized'`.
        w_nominal: Nominal slip speed [rad/s] for event tolerances. Build-time option; default
            `1.0`.
        start_mode: Mode to start in (default: found from the initial state). Build-time option;
            default `None`.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): braked flange.
        - `flange_b` (Flange): braked flange (other side).
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `f_normalized` (RealInput, 1): normalized normal force (0..1); only with
            `normal_force='normalized'`; must be connected.
        - `fn_in` (RealInput, N): normal force; only with `normal_force='absolute'`; must be
            connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.

    Modes:
        - `-1` backward: sliding with `w_rel < 0`, `tau = -cgeo fn mu(-w_rel)`, while `w_rel <=
            0` and `fn > 0`.
        - `0` stuck: the slip angle is held (a rigid constraint, like a gear), the torque
            follows from the rest of the model, while `|tau| <= tau0_max = peak mu(0) cgeo fn`
            and `fn >= 0`.
        - `1` forward: sliding with `w_rel > 0`, `tau = cgeo fn mu(w_rel)`, while `w_rel >= 0`
            and `fn > 0`.
        - `2` free: no normal force, `tau = 0`, while `fn <= 0`.
        - Pinned sliding: forward or backward where other stuck elements hold the slip at zero
            (a loop across gears); the element slides at `tau = +-cgeo fn mu(0)` with zero slip
            while the torque it would carry stuck exceeds `tau0_max`.
    """

    slip_flanges = ("flange_a",)  # read by gearlib.checks; both flanges move together
    rigid_groups = (("flange_a", "flange_b"),)
    use_support = Option(False, "True: a support flange carries the reaction torque")
    flange_a = Flange("braked flange")
    flange_b = Flange("braked flange (other side)")
    support = Support("housing", required=True, condition="use_support")
    phi_rel = Variable("rad", "angle relative to the support", nominal=1e-3)

    def phi_support(self):
        return self.support.phi if self.use_support else 0

    def slip_angle(self):
        return self.flange_a.phi - self.phi_support()

    def equations(self):
        eqs = [
            self.flange_b.phi == self.flange_a.phi,
            self.phi_rel == self.flange_a.phi - self.phi_support(),
            self.w_rel == der(self.flange_a.phi) - der(self.phi_support()),
            self.flange_a.tau + self.flange_b.tau == self.tau,
        ]
        if self.use_support:
            eqs.append(self.support.tau == -self.tau)
        return eqs + self.friction_equations()


class OneWayClutch(Clutch):
    """Freewheel in parallel with a friction clutch (MSL ``OneWayClutch``): the slip ``w_rel =
    der(flange_b.phi - flange_a.phi)`` never becomes negative.

    Sliding forward, ``tau = cgeo max(fn, 0) mu(w_rel)`` (0 while the clutch is released: the
    freewheel overruns). Stuck, the freewheel and the clutch hold the slip angle together and the
    torque follows from the rest of the model in the locking direction. Only one constraint torque
    is introduced for the freewheel and the clutch together, so their parallel connection is
    determinate. The friction law and the normal force are those of :class:`Clutch`.

    Parameters:
        mu_k: Kinetic friction coefficient (at large slip). Unit `1`; required; must be
            non-negative.
        mu_s: Friction coefficient at zero slip (default mu_k). Unit `1`; default: not given;
            must be non-negative.
        w_stb: Stribeck velocity. Unit `rad/s`; default `1.0`; must be positive.
        delta: Stribeck exponent. Unit `1`; default `1.0`; must be positive.
        peak: Static (breakaway) torque / sliding torque at zero slip. Unit `1`; default `1.0`.
        cgeo: Geometry constant: torque = cgeo * mu * fn. Unit `m`; default: not given; must be
            positive.
        n_disks: Number of friction disks (Eq. 14). Unit `1`; default: not given; must be
            positive.
        r_outer: Outer disk radius (Eq. 14). Unit `m`; default: not given; must be positive.
        r_inner: Inner disk radius (Eq. 14). Unit `m`; default: not given; must be non-negative.
        fn_max: Maximum normal force (scales f_normalized; nominal force). Unit `N`; default
            `1.0`; must be non-negative.
        mu_table: [(w, mu), ...] friction table for w >= 0 (replaces the Stribeck law).
            Build-time option; default `None`.
        normal_force: 'normalized': fn = fn_max * f_normalized; 'absolute': fn = fn_in [N].
            Build-time option; one of `'normalized'`, `'absolute'`; default `'normalized'`.
        w_nominal: Nominal slip speed [rad/s] for event tolerances. Build-time option; default
            `1.0`.
        start_mode: Mode to start in (default: found from the initial state). Build-time option;
            default `None`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): driving side.
        - `flange_b` (Flange): driven side.
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `f_normalized` (RealInput, 1): normalized normal force (0..1); only with
            `normal_force='normalized'`; must be connected.
        - `fn_in` (RealInput, N): normal force; only with `normal_force='absolute'`; must be
            connected.

    Modes:
        - `0` stuck: the freewheel (and the clutch) hold the slip angle; the torque may take any
            value in the locking direction; forward sliding starts when it exceeds `tau0_max =
            peak mu(0) cgeo fn` (the engaged clutch's static capacity), or `1e-4 mu(0) cgeo
            fn_max` while released (as MSL).
        - `1` forward: `w_rel >= 0`, `tau = cgeo max(fn, 0) mu(w_rel)`.
        - There is no backward or free mode: start values must have `w_rel >= 0`.
    """

    def modes(self):
        w, tau = self.w_rel, self.tau
        fn = ca.fmax(self.fn, 0)
        g = self.geometry()
        wn = float(self.w_nominal)
        tnom = max(self._nominal("fn_max") * self._nominal("mu_k")
                   * (self._nominal("cgeo") if self._params["cgeo"].given
                      else self._nominal("r_outer", "n_disks")), 1e-9)
        low = 1e-4 * self.mu0() * g * self.fn_max  # the released freewheel's breakaway torque
        capacity = ca.fmax(self.tau0_max, low)
        return ModeSet({
            FORWARD: Mode("forward", [tau == g * fn * self.mu(w)],
                          [Invariant(w, "w_rel >= 0", wn, strict=True)], [STUCK]),
            STUCK: Mode("stuck", [Hold(self.slip_angle(), "phi_lock", reaction=tau,
                                       capacity=ca.fmax(capacity, 1e-12 * tnom))],
                        [Invariant(capacity - tau, "tau <= tau0_max", tnom)], [FORWARD]),
        }, start_order=([self.start_mode] if self.start_mode is not None else [])
            + [m for m in (FORWARD, STUCK) if m != self.start_mode])


class BearingFriction(ConditionalHeatPort):
    """Coulomb friction in a bearing (MSL ``BearingFriction``): ``flange_a`` and ``flange_b`` turn
    together (``phi_rel`` relative to the support) and friction ``tau`` acts against the support,
    ``flange_a.tau + flange_b.tau = tau``.

    ``tau_pos`` is a table of rows ``(w [rad/s], tau [N.m])`` from ``w = 0``, interpolated
    linearly and extrapolated from the last two rows; sliding forward ``tau = tau_pos(w_rel)``,
    backward ``tau = -tau_pos(-w_rel)``. The loss ``tau w_rel`` [W] is dissipated, or with
    ``use_heat_port=True`` flows out of ``heat_port``
    (:class:`~gearlib.components.thermal.ConditionalHeatPort`).

    Parameters:
        peak: Static (breakaway) torque / sliding torque at zero speed. Unit `1`; default `1.0`.
        tau_pos: Rows (w [rad/s], friction torque [N.m]) for w >= 0. Build-time option; default
            `((0.0, 1.0),)`.
        w_nominal: Nominal slip speed [rad/s] for event tolerances. Build-time option; default
            `1.0`.
        use_support: True: a support flange carries the reaction torque. Build-time option;
            default `False`.
        use_heat_port: True: the loss flows out of a heat port (heat_port) as heat. Build-time
            option; one of `False`, `True`; default `False`.

    Ports:
        - `flange_a` (Flange): bearing flange.
        - `flange_b` (Flange): bearing flange (other side).
        - `heat_port` (HeatPort): the element's loss leaves here as heat (heat_port.Q_flow =
            -loss_power); only with `use_heat_port=True`; must be connected.
        - `support` (Support): housing; only with `use_support=True`; must be connected.

    Modes:
        - `-1` backward: `tau = -tau_pos(-w_rel)`, while `w_rel <= 0`.
        - `0` stuck: the shaft is held against the support while `|tau| <= tau0_max = peak
            tau_pos(0)`.
        - `1` forward: `tau = tau_pos(w_rel)`, while `w_rel >= 0`.
        - Pinned sliding as in `Clutch`, where another element holds the shaft.
    """

    slip_flanges = ("flange_a",)  # read by gearlib.checks; both flanges move together
    rigid_groups = (("flange_a", "flange_b"),)
    tau_pos = Option(((0.0, 1.0),), "rows (w [rad/s], friction torque [N.m]) for w >= 0")
    peak = Parameter(1.0, "1", "static (breakaway) torque / sliding torque at zero speed",
                     check=lambda v: None if v >= 1 else "must be >= 1")
    w_nominal = Option(1.0, "nominal slip speed [rad/s] for event tolerances")
    use_support = Option(False, "True: a support flange carries the reaction torque")
    flange_a = Flange("bearing flange")
    flange_b = Flange("bearing flange (other side)")
    support = Support("housing", required=True, condition="use_support")
    phi_rel = Variable("rad", "angle relative to the support", nominal=1e-3)
    w_rel = Variable("rad/s", "speed relative to the support")
    tau = Variable("N.m", "friction torque")
    tau0_max = Variable("N.m", "static (breakaway) torque")

    def __init__(self, name=None, **kw):
        super().__init__(name, **kw)
        try:
            rows = tuple((float(w), float(t)) for w, t in self.tau_pos)
        except (TypeError, ValueError):
            rows = ()
        ws = [w for w, _ in rows]
        if not rows or ws[0] != 0.0 or any(b <= a for a, b in pairwise(ws)) \
                or any(t < 0 for _, t in rows):
            raise ParameterError(f"{self.describe()}: tau_pos must be rows (w, tau) starting at "
                                 f"w = 0 with increasing speeds and torques >= 0, got "
                                 f"{self.tau_pos!r}")
        self._rows = rows

    def friction(self, w):
        """Sliding friction torque at the speed ``w >= 0``."""
        return linear_table([w_ for w_, _ in self._rows], [t for _, t in self._rows], w)

    def equations(self):
        ps = self.support.phi if self.use_support else 0
        eqs = [
            self.flange_b.phi == self.flange_a.phi,
            self.phi_rel == self.flange_a.phi - ps,
            self.w_rel == der(self.flange_a.phi) - der(ps),
            self.flange_a.tau + self.flange_b.tau == self.tau,
            self.tau0_max == self.peak * self._rows[0][1],
        ]
        if self.use_support:
            eqs.append(self.support.tau == -self.tau)
        return eqs + self.heat_port_equations()

    def modes(self):
        w, tau = self.w_rel, self.tau
        wn = float(self.w_nominal)
        tnom = max(max(t for _, t in self._rows), 1e-9)
        over = Pinned(STUCK, Invariant(tau - self.tau0_max, "pinned: stuck tau >= tau0_max", tnom))
        under = Pinned(STUCK, Invariant(-self.tau0_max - tau, "pinned: stuck tau <= -tau0_max",
                                        tnom))
        return ModeSet({
            FORWARD: Mode("forward", [tau == self.friction(w)],
                          [Invariant(w, "w_rel >= 0", wn, strict=True)], [STUCK, BACKWARD],
                          pinned=over),
            BACKWARD: Mode("backward", [tau == -self.friction(-w)],
                           [Invariant(-w, "w_rel <= 0", wn, strict=True)], [STUCK, FORWARD],
                           pinned=under),
            STUCK: Mode("stuck", [Hold(self.phi_rel, "phi_lock", reaction=tau,
                                       capacity=ca.fmax(self.tau0_max, 1e-12 * tnom))],
                        [Invariant(self.tau0_max - tau, "tau <= tau0_max", tnom),
                         Invariant(self.tau0_max + tau, "tau >= -tau0_max", tnom)],
                        [FORWARD, BACKWARD]),
        }, start_order=[STUCK, FORWARD, BACKWARD])

    def loss(self):
        return self.tau * self.w_rel

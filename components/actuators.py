"""Electromagnetic clutch actuator (EMA coil), paper Eqs. 16-18.

Coil circuit (Eq. 16a), with the total air gap ``g = h0 + N_d h_d`` [m]:
``L = mu0 A_p N_w^2 / (2 g)`` [H], ``L di/dt + R_c i = v`` [V]. Normal force (Eq. 16b):
``fn = mu0 A_p N_w^2 I^2 / (4 g^2) - k_s h_d`` [N] with ``I = min(|i|, I_sat)`` when the
saturation current ``I_sat`` is given (Eqs. 17-18). The output ``fn`` drives a
``Clutch(normal_force="absolute")`` through its input ``fn_in``.

Gap: the paper gives no law for the dynamic gap ``h_d``; it is a fixed parameter (default 0,
the fully engaged pack), so ``L`` is constant and the force does no mechanical work.

Calibration: with the Table IV numbers Eq. 17 gives about 24 times the rated 70 lb-ft static
torque. :func:`calibrate_static_torque` (or :meth:`ElectromagneticActuator.calibrated`) finds the
effective gap ``h_eff`` (the project default: both ``L`` and the force follow from it) or the
saturation current ``I_sat`` that gives a rated static torque at a rated voltage;
:func:`ema_rating` / :meth:`ElectromagneticActuator.rating` report force, torque, inductance and
``L/R_c``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from gearlib import Component, Parameter, Pin, Quantity, RealOutput, Variable, der
from gearlib.errors import ParameterError

from .friction import multidisk_cgeo

__all__ = ["MU0", "ElectromagneticActuator", "EMARating", "ema_rating",
           "calibrate_static_torque", "clutch_cgeo"]

#: Permeability of free space [H/m] (Table IV: 4 pi 1e-7 N/A^2).
MU0 = 4.0e-7 * math.pi


class ElectromagneticActuator(Component):
    """EMA clutch coil: pins ``p``/``n`` (``v = p.v - n.v``, ``i = p.i``), output ``fn`` [N].

    Equations (module docstring): ``L der(i) + R_c i = v``, ``L = mu0 A_p N_w^2 / (2 g)``,
    ``fn = mu0 A_p N_w^2 min(|i|, I_sat)^2 / (4 g^2) - k_s h_d``, ``g = h0 + N_d h_d``.
    Stores ``L i^2 / 2`` [J], dissipates ``R_c i^2`` [W].

    Parameters:
        A_p: Pole face area. Unit `m2`; required; must be positive.
        N_w: Number of coil windings. Unit `1`; required; must be positive.
        h0: Nominal static air gap (or a calibrated effective gap). Unit `m`; required; must be
            positive.
        R_c: Coil resistance. Unit `Ohm`; required; must be positive.
        N_d: Number of friction disks (dynamic gaps in series). Unit `1`; default `1.0`; must be
            positive.
        h_d: Dynamic air gap per disk (fixed). Unit `m`; default `0.0`; must be non-negative.
        k_s: Separator spring stiffness. Unit `N/m`; default `0.0`; must be non-negative.
        I_sat: Coil saturation current (none if not given). Unit `A`; default: not given; must
            be positive.
        mu0: Permeability of free space. Unit `H/m`; default `1.2566370614359173e-06`; must be
            positive.
        i0: Initial coil current (fixed if given). Unit `A`; default: not given.

    Ports:
        - `p` (Pin): coil positive terminal.
        - `n` (Pin): coil negative terminal.
        - `fn` (RealOutput, N): normal (actuation) force on the disk pack.
    """

    A_p = Parameter(description="pole face area", unit="m2", positive=True)
    N_w = Parameter(description="number of coil windings", unit="1", positive=True)
    h0 = Parameter(description="nominal static air gap (or a calibrated effective gap)",
                   unit="m", positive=True)
    R_c = Parameter(description="coil resistance", unit="Ohm", positive=True)
    N_d = Parameter(1.0, "1", "number of friction disks (dynamic gaps in series)", positive=True)
    h_d = Parameter(0.0, "m", "dynamic air gap per disk (fixed)", nonnegative=True)
    k_s = Parameter(0.0, "N/m", "separator spring stiffness", nonnegative=True)
    I_sat = Parameter(None, "A", "coil saturation current (none if not given)", positive=True)
    mu0 = Parameter(MU0, "H/m", "permeability of free space", positive=True)
    i0 = Parameter(None, "A", "initial coil current (fixed if given)")

    p = Pin("coil positive terminal")
    n = Pin("coil negative terminal")
    fn = RealOutput("N", "normal (actuation) force on the disk pack")

    v = Variable("V", "coil voltage p.v - n.v")
    i = Variable("A", "coil current from p to n", start="i0", state=1)
    L = Variable("H", "coil inductance")

    def unused_parameters(self):
        if self._params["I_sat"].given:
            return {}
        return {"I_sat": "built without I_sat, the coil does not saturate; build the actuator "
                         "with I_sat to model saturation"}

    # ---- expressions ------------------------------------------------------------------------
    def gap(self):
        return self.h0 + self.N_d * self.h_d

    def inductance(self):
        return self.mu0 * self.A_p * self.N_w ** 2 / (2 * self.gap())

    def force(self, current):
        if self._params["I_sat"].given:
            current = ca.fmin(ca.fabs(current), self.I_sat)
        return (self.mu0 * self.A_p * self.N_w ** 2 * current ** 2 / (4 * self.gap() ** 2)
                - self.k_s * self.h_d)

    def equations(self):
        return [
            self.v == self.p.v - self.n.v,
            0 == self.p.i + self.n.i,
            self.i == self.p.i,
            self.L == self.inductance(),
            self.inductance() * der(self.i) + self.R_c * self.i == self.v,
            self.fn == self.force(self.i),
        ]

    def stored_energy(self):
        return 0.5 * self.inductance() * self.i ** 2

    def dissipated_power(self):
        return self.R_c * self.i ** 2

    # ---- rating and calibration -------------------------------------------------------------
    def _value(self, name):
        v = self._params[name].value
        if v is None:
            return None
        if not isinstance(v, float):
            raise ParameterError(f"{self.describe()}: parameter {name} is an expression of other "
                                 f"parameters; rating() needs numbers")
        return v

    def rating(self, V, mu_s, *, cgeo=None, n_disks=None, r_outer=None, r_inner=None):
        """:class:`EMARating` of this coil at the steady voltage ``V`` [V] on a clutch with
        static friction ``mu_s`` and geometry ``cgeo`` [m] or ``n_disks, r_outer, r_inner``."""
        names = ("A_p", "N_w", "h0", "R_c", "N_d", "h_d", "k_s", "I_sat", "mu0")
        return ema_rating(V=V, mu_s=mu_s, cgeo=cgeo, n_disks=n_disks, r_outer=r_outer,
                          r_inner=r_inner, **{k: self._value(k) for k in names})

    @classmethod
    def calibrated(cls, name=None, *, T_static, V, mu_s, by="gap", cgeo=None, n_disks=None,
                   r_outer=None, r_inner=None, **params):
        """An actuator calibrated to the static clutch torque ``T_static`` [N.m] at the steady
        voltage ``V`` [V]: ``by="gap"`` replaces ``h0`` by the effective gap ``h_eff``,
        ``by="saturation"`` sets ``I_sat``. ``params`` are the actuator's parameters (``A_p``,
        ``N_w``, ``h0``, ``R_c``, ...; numbers or Quantities). The result's ``calibration``
        attribute holds the :class:`EMARating` at ``V``."""
        geo = dict(cgeo=cgeo, n_disks=n_disks, r_outer=r_outer, r_inner=r_inner)
        coil = {k: v for k, v in params.items() if k in _COIL_ARGS}
        value = calibrate_static_torque(T_static=T_static, V=V, mu_s=mu_s, by=by, **geo, **coil)
        params = dict(params)
        params["h0" if by == "gap" else "I_sat"] = value
        act = cls(name, **params)
        act.calibration = act.rating(V, mu_s, **geo)
        return act


_COIL_ARGS = ("A_p", "N_w", "h0", "R_c", "N_d", "h_d", "k_s", "mu0", "I_sat")


@dataclass(frozen=True)
class EMARating:
    """Steady-state rating of an EMA coil at a voltage (SI units)."""

    V: float  #: coil voltage [V]
    I: float  #: steady coil current V / R_c [A]
    I_force: float  #: current the force sees, min(I, I_sat) [A]
    gap: float  #: total air gap h0 + N_d h_d [m]
    f_max: float  #: normal force at I [N]
    T_static: float  #: static clutch torque mu_s f_max cgeo [N.m]
    L: float  #: coil inductance [H]
    tau: float  #: coil time constant L / R_c [s]

    def __str__(self):
        return (f"EMA at {self.V:g} V: I = {self.I:.4g} A (force current {self.I_force:.4g} A), "
                f"gap = {self.gap * 1e3:.4g} mm, f_max = {self.f_max:.5g} N, "
                f"T_static = {self.T_static:.5g} N.m, L = {self.L:.4g} H, "
                f"L/R_c = {self.tau:.4g} s")


def _si(where, value, unit, *, positive=False, nonnegative=False, optional=False):
    if value is None:
        if optional:
            return None
        raise ParameterError(f"{where} is required ({unit})")
    if isinstance(value, Quantity):
        try:
            value = value.to(unit)
        except ValueError as exc:
            raise ParameterError(f"{where}: {exc}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where} must be a number or a Quantity, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{where} = {value} is not finite")
    if positive and not value > 0:
        raise ParameterError(f"{where} = {value:g} [{unit}] must be > 0")
    if nonnegative and not value >= 0:
        raise ParameterError(f"{where} = {value:g} [{unit}] must be >= 0")
    return value


def clutch_cgeo(*, cgeo=None, n_disks=None, r_outer=None, r_inner=None):
    """Clutch geometry constant [m] (torque = mu fn cgeo): ``cgeo`` directly or the multi-disk
    form of Eq. 14 from ``n_disks``, ``r_outer``, ``r_inner`` (as ``Clutch``)."""
    if cgeo is not None:
        if any(x is not None for x in (n_disks, r_outer, r_inner)):
            raise ParameterError("clutch geometry: give either cgeo or n_disks, r_outer, r_inner")
        return _si("clutch cgeo", cgeo, "m", positive=True)
    n = _si("clutch n_disks", n_disks, "1", positive=True)
    ro = _si("clutch r_outer", r_outer, "m", positive=True)
    ri = _si("clutch r_inner", r_inner, "m", nonnegative=True)
    if not ri < ro:
        raise ParameterError(f"clutch geometry: r_inner = {ri:g} m must be smaller than "
                             f"r_outer = {ro:g} m")
    return multidisk_cgeo(n, ro, ri)


def _coil(where, A_p, N_w, h0, R_c, N_d, h_d, k_s, mu0):
    return dict(A_p=_si(f"{where} A_p", A_p, "m2", positive=True),
                N_w=_si(f"{where} N_w", N_w, "1", positive=True),
                h0=_si(f"{where} h0", h0, "m", positive=True),
                R_c=_si(f"{where} R_c", R_c, "Ohm", positive=True),
                N_d=_si(f"{where} N_d", N_d, "1", positive=True),
                h_d=_si(f"{where} h_d", h_d, "m", nonnegative=True),
                k_s=_si(f"{where} k_s", k_s, "N/m", nonnegative=True),
                mu0=_si(f"{where} mu0", mu0, "H/m", positive=True))


def ema_rating(*, A_p, N_w, h0, R_c, V, mu_s, N_d=1.0, h_d=0.0, k_s=0.0, I_sat=None, mu0=MU0,
               cgeo=None, n_disks=None, r_outer=None, r_inner=None) -> EMARating:
    """Steady rating (Eqs. 16-18) of a coil at voltage ``V`` on a clutch (``mu_s`` and geometry
    as :func:`clutch_cgeo`). Arguments are SI numbers or Quantities."""
    c = _coil("ema_rating:", A_p, N_w, h0, R_c, N_d, h_d, k_s, mu0)
    V = _si("ema_rating: V", V, "V")
    mu_s = _si("ema_rating: mu_s", mu_s, "1", nonnegative=True)
    I_sat = _si("ema_rating: I_sat", I_sat, "A", positive=True, optional=True)
    g = clutch_cgeo(cgeo=cgeo, n_disks=n_disks, r_outer=r_outer, r_inner=r_inner)
    k = c["mu0"] * c["A_p"] * c["N_w"] ** 2
    gap = c["h0"] + c["N_d"] * c["h_d"]
    I = V / c["R_c"]
    If = min(abs(I), I_sat) if I_sat is not None else abs(I)
    f = k * If ** 2 / (4 * gap ** 2) - c["k_s"] * c["h_d"]
    L = k / (2 * gap)
    return EMARating(V=V, I=I, I_force=If, gap=gap, f_max=f, T_static=mu_s * f * g, L=L,
                     tau=L / c["R_c"])


def calibrate_static_torque(*, T_static, V, mu_s, A_p, N_w, h0, R_c, by="gap", N_d=1.0,
                            h_d=0.0, k_s=0.0, mu0=MU0, cgeo=None, n_disks=None, r_outer=None,
                            r_inner=None, I_sat=None):
    """The effective gap ``h_eff`` [m] (``by="gap"``, replaces ``h0``) or the saturation current
    ``I_sat`` [A] (``by="saturation"``) for which the coil at steady voltage ``V`` holds the
    static clutch torque ``T_static = mu_s fn cgeo`` [N.m].

    Gap: ``h_eff + N_d h_d = sqrt(mu0 A_p N_w^2 I^2 / (4 (f + k_s h_d)))`` with ``I = V / R_c``
    and ``f = T_static / (mu_s cgeo)``. Saturation: ``I_sat = 2 (h0 + N_d h_d)
    sqrt((f + k_s h_d) / (mu0 A_p N_w^2))``, which must be below ``V / R_c`` (saturation can only
    lower the force). ``I_sat`` (gap calibration only) limits the current the force sees.
    """
    where = f"calibrate_static_torque(by={by!r}):"
    if by not in ("gap", "saturation"):
        raise ParameterError(f"{where} by must be 'gap' or 'saturation'")
    c = _coil(where, A_p, N_w, h0, R_c, N_d, h_d, k_s, mu0)
    T = _si(f"{where} T_static", T_static, "N.m", positive=True)
    V = _si(f"{where} V", V, "V", positive=True)
    mu_s = _si(f"{where} mu_s", mu_s, "1", positive=True)
    g = clutch_cgeo(cgeo=cgeo, n_disks=n_disks, r_outer=r_outer, r_inner=r_inner)
    f_req = T / (mu_s * g)
    k = c["mu0"] * c["A_p"] * c["N_w"] ** 2
    I = V / c["R_c"]
    pull = f_req + c["k_s"] * c["h_d"]  # magnetic force needed
    if by == "gap":
        sat = _si(f"{where} I_sat", I_sat, "A", positive=True, optional=True)
        If = min(I, sat) if sat is not None else I
        h_eff = math.sqrt(k * If ** 2 / (4 * pull)) - c["N_d"] * c["h_d"]
        if not h_eff > 0:
            raise ParameterError(f"{where} the rated torque {T:g} N.m needs a total gap of "
                                 f"{h_eff + c['N_d'] * c['h_d']:.4g} m, less than the dynamic "
                                 f"gaps N_d h_d = {c['N_d'] * c['h_d']:.4g} m")
        return h_eff
    if I_sat is not None:
        raise ParameterError(f"{where} I_sat is what this calibration computes; do not give it")
    gap = c["h0"] + c["N_d"] * c["h_d"]
    I_sat = 2 * gap * math.sqrt(pull / k)
    if not I_sat < I:
        f_unsat = k * I ** 2 / (4 * gap ** 2) - c["k_s"] * c["h_d"]
        raise ParameterError(f"{where} at {V:g} V the unsaturated force is {f_unsat:.4g} N, "
                             f"below the {f_req:.4g} N the rated torque {T:g} N.m needs; "
                             f"saturation can only lower the force (calibrate by='gap')")
    return I_sat

"""Parameters of the NASA Chariot two-speed gearbox model, in one place.

Every entry has an SI value, an SI unit string, a description and a *source*: the table or
equation of the paper (``shared/paper/two-speed-gearbox-paper.txt`` beside the repository, i.e.
``../shared/paper/...`` from its root), ``assumed: <reason>`` or ``derived: <formula> from
<inputs>``. Imperial values of the paper are converted at this boundary with
:func:`gearlib.units.convert` (``lb``/``oz`` are pound-/ounce-force there).

Sign conventions used by the consumers (gearlib model and ``benchmarks/scipy_chariot.py``):
paper coordinates ``q = [phi_m, phi_cd1, phi_cf1, phi_cd2, phi_cf2, phi_L]`` (Eq. 9); every
external mesh reverses the direction (Eq. 1), so the output turns opposite to the motor in both
gears (Eq. 3); gear ratios ``n12 = Z1/Z2`` etc. (Eq. 2).

Use::

    from gearlib.systems.chariot.parameters import chariot_parameters, PARAMETERS
    p = chariot_parameters({"b_g12": 0.02})   # SI floats; derived entries follow their inputs

Overriding an input (e.g. a face width) recomputes the entries derived from it; overriding a
derived entry (e.g. ``J_g2``) replaces it. ``python -m gearlib.systems.chariot.parameters``
prints the table, the natural frequencies and the steady-state checks; ``--write-docs`` refreshes
the generated table in ``docs/chariot_parameters.md``.
"""
from __future__ import annotations

import difflib
import math
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Callable

from gearlib.units import convert


@dataclass(frozen=True)
class ChariotParameter:
    """One model parameter: ``value`` [SI, in ``unit``], ``description``, ``source``."""

    value: float
    unit: str
    description: str
    source: str

    @property
    def kind(self) -> str:
        """'paper', 'assumed', 'derived' or 'override' (from the source text)."""
        s = self.source
        for k in ("assumed", "derived", "override"):
            if s.startswith(k):
                return k
        return "paper"


@dataclass(frozen=True)
class _Derived:
    fn: Callable[[dict], float]
    unit: str
    description: str
    source: str


def _in(x):
    return convert(x, "in", "m")


def _disk(rho, d, b):
    """Solid disk: J = m r^2/2 = rho pi b d^4 / 32 [kg.m2]."""
    return rho * math.pi * b * d ** 4 / 32.0


def _annulus(rho, r_o, r_i, t):
    """Annular disk: J = rho pi t (r_o^4 - r_i^4) / 2 [kg.m2]."""
    return rho * math.pi * t * (r_o ** 4 - r_i ** 4) / 2.0


def _shaft(G, d, L):
    """Solid round shaft: k = G J_p / L, J_p = pi d^4 / 32 [N.m/rad]."""
    return G * math.pi * d ** 4 / (32.0 * L)


P = ChariotParameter
D = _Derived

# The table, in reading order. A derived entry may only use entries above it.
_ENTRIES: "OrderedDict[str, ChariotParameter | _Derived]" = OrderedDict([
    # ---- drive motors (two identical brushless servo motors) --------------------------------
    ("J_m", P(convert(0.102, "ozf.in.s2", "kg.m2"), "kg.m2",
              "rotor inertia of one motor", "Table II (0.102 oz-in-s^2, per motor)")),
    ("R_m", P(4.0, "Ohm", "armature circuit resistance", "Table II")),
    ("L_m", P(13.27e-3, "H", "armature inductance", "Table II")),
    ("k_mb", P(1.1745, "V.s/rad", "back-EMF constant",
               "Table II (listed as 'V/sec', read as V s/rad: equal to k_mt in SI)")),
    ("k_mt", P(1.1745, "N.m/A", "torque constant", "Table II")),
    ("V_m_max", P(300.0, "V", "PID output (armature voltage) limit, +-",
                  "assumed: motors rated 300 V DC (paper text); inactive in normal operation")),
    # ---- PID speed controller, Eq. 12b with e = Omega_set - Omega_m ---------------------------
    ("kp", P(0.01 * 60.0 / (2.0 * math.pi), "V.s/rad", "proportional gain",
             "Table II (0.01 V per rpm of speed error; 0.01*60/(2 pi) V s/rad)")),
    ("kI", P(0.1 * 60.0 / (2.0 * math.pi), "V/rad", "integral gain",
             "Table II (0.1 V/(rpm s); 0.1*60/(2 pi) V/rad)")),
    ("kd", P(0.001 * 60.0 / (2.0 * math.pi), "V.s2/rad", "derivative gain (ideal, on measured speed)",
             "Table II (0.001 V s/rpm; 0.001*60/(2 pi) V s^2/rad)")),
    ("Omega_set", P(convert(800.0, "rpm", "rad/s"), "rad/s", "motor speed set point",
                    "Table II (800 rpm)")),
    # ---- gears (Table I), AISI 9310, solid disks at the pitch diameter -----------------------
    ("Z1", P(16.0, "1", "teeth, motor pinion (gear 1)", "Table I")),
    ("Z2", P(63.0, "1", "teeth, bull gear (gear 2)", "Table I")),
    ("Z3", P(20.0, "1", "teeth, gear 3 (low path, on clutch 1 flange)", "Table I")),
    ("Z4", P(42.0, "1", "teeth, gear 4 (layshaft)", "Table I")),
    ("Z5", P(21.0, "1", "teeth, gear 5 (layshaft)", "Table I")),
    ("Z6", P(41.0, "1", "teeth, gear 6 (output, on clutch 2 flange)", "Table I")),
    ("n12", D(lambda p: p["Z1"] / p["Z2"], "1", "gear ratio, mesh 1-2", "derived: Z1/Z2 (Eq. 2)")),
    ("n34", D(lambda p: p["Z3"] / p["Z4"], "1", "gear ratio, mesh 3-4", "derived: Z3/Z4 (Eq. 2)")),
    ("n56", D(lambda p: p["Z5"] / p["Z6"], "1", "gear ratio, mesh 5-6", "derived: Z5/Z6 (Eq. 2)")),
    ("d_g1", P(_in(2.000), "m", "pitch diameter, gear 1", "Table I (2.000 in)")),
    ("d_g2", P(_in(7.875), "m", "pitch diameter, gear 2", "Table I (7.875 in)")),
    ("d_g3", P(_in(2.000), "m", "pitch diameter, gear 3", "Table I (2.000 in)")),
    ("d_g4", P(_in(4.200), "m", "pitch diameter, gear 4", "Table I (4.200 in)")),
    ("d_g5", P(_in(2.100), "m", "pitch diameter, gear 5", "Table I (2.100 in)")),
    ("d_g6", P(_in(4.100), "m", "pitch diameter, gear 6", "Table I (4.100 in)")),
    ("b_g12", P(_in(1.0), "m", "face width, gears 1-2 (8 teeth/in)",
                "assumed: 8/P_d = 1.0 in = 2.5 circular pitches, the compact end of the usual "
                "8/P_d..16/P_d (about 3-5 p) range, for a lightweight aerospace-style gearbox")),
    ("b_g36", P(_in(0.8), "m", "face width, gears 3-6 (10 teeth/in)",
                "assumed: 8/P_d = 0.8 in, same rule as b_g12")),
    ("rho_steel", P(7850.0, "kg/m3", "density of AISI 9310 gear steel (also clutch steel)",
                    "assumed: handbook density of low-alloy steel, 7.85 g/cm^3 (Table I text: "
                    "gears of AISI 9310)")),
    ("J_g1", D(lambda p: _disk(p["rho_steel"], p["d_g1"], p["b_g12"]), "kg.m2", "inertia, gear 1",
               "derived: rho pi b d^4/32 (solid disk) from rho_steel, d_g1, b_g12")),
    ("J_g2", D(lambda p: _disk(p["rho_steel"], p["d_g2"], p["b_g12"]), "kg.m2",
               "inertia, gear 2 (bull gear; counted once, see Eq. 10a note)",
               "derived: rho pi b d^4/32 (solid disk) from rho_steel, d_g2, b_g12")),
    ("J_g3", D(lambda p: _disk(p["rho_steel"], p["d_g3"], p["b_g36"]), "kg.m2", "inertia, gear 3",
               "derived: rho pi b d^4/32 (solid disk) from rho_steel, d_g3, b_g36")),
    ("J_g4", D(lambda p: _disk(p["rho_steel"], p["d_g4"], p["b_g36"]), "kg.m2", "inertia, gear 4",
               "derived: rho pi b d^4/32 (solid disk) from rho_steel, d_g4, b_g36")),
    ("J_g5", D(lambda p: _disk(p["rho_steel"], p["d_g5"], p["b_g36"]), "kg.m2", "inertia, gear 5",
               "derived: rho pi b d^4/32 (solid disk) from rho_steel, d_g5, b_g36")),
    ("J_g6", D(lambda p: _disk(p["rho_steel"], p["d_g6"], p["b_g36"]), "kg.m2", "inertia, gear 6",
               "derived: rho pi b d^4/32 (solid disk) from rho_steel, d_g6, b_g36")),
    # ---- EMA multi-disk clutches (two identical), Table IV ------------------------------------
    ("R_o", P(_in(2.3125), "m", "clutch disk outer radius", "Table IV (2.3125 in)")),
    ("R_d", P(_in(0.5625), "m", "clutch disk inner radius", "Table IV (0.5625 in)")),
    ("N_d", P(4.0, "1", "number of clutch disks", "Table IV")),
    ("t_cd", P(_in(0.5), "m", "equivalent steel thickness of the disk side (annulus R_d..R_o)",
               "assumed: input hub plus the inner plates of a 4-disk pack, ~1/2 in of steel")),
    ("t_cf", P(_in(0.75), "m", "equivalent steel thickness of the flange side (annulus R_d..R_o)",
               "assumed: outer plates, carrier and armature/end plate, ~3/4 in of steel")),
    ("J_cd1", D(lambda p: _annulus(p["rho_steel"], p["R_o"], p["R_d"], p["t_cd"]), "kg.m2",
                "inertia, clutch 1 (low-speed) disk side",
                "derived: rho pi t (R_o^4 - R_d^4)/2 from rho_steel, R_o, R_d, t_cd")),
    ("J_cf1", D(lambda p: _annulus(p["rho_steel"], p["R_o"], p["R_d"], p["t_cf"]), "kg.m2",
                "inertia, clutch 1 flange side",
                "derived: rho pi t (R_o^4 - R_d^4)/2 from rho_steel, R_o, R_d, t_cf")),
    ("J_cd2", D(lambda p: _annulus(p["rho_steel"], p["R_o"], p["R_d"], p["t_cd"]), "kg.m2",
                "inertia, clutch 2 (high-speed) disk side",
                "derived: rho pi t (R_o^4 - R_d^4)/2 from rho_steel, R_o, R_d, t_cd")),
    ("J_cf2", D(lambda p: _annulus(p["rho_steel"], p["R_o"], p["R_d"], p["t_cf"]), "kg.m2",
                "inertia, clutch 2 flange side",
                "derived: rho pi t (R_o^4 - R_d^4)/2 from rho_steel, R_o, R_d, t_cf")),
    ("cgeo", D(lambda p: p["N_d"] * 4.0 * (p["R_o"] ** 3 - p["R_d"] ** 3)
               / (3.0 * (p["R_o"] ** 2 - p["R_d"] ** 2)), "m",
               "clutch geometry factor: friction torque = mu * f_n * cgeo",
               "derived: N_d 4 (R_o^3 - R_d^3)/(3 (R_o^2 - R_d^2)) (Eq. 14) from N_d, R_o, R_d")),
    ("mu_s", P(0.12, "1", "static friction coefficient (Stribeck, zero slip)", "Table IV")),
    ("mu_k", P(0.062, "1", "kinetic friction coefficient (Stribeck, large slip)",
               "Table IV (measured at 1800 rpm)")),
    ("Omega_stb", P(0.001, "rad/s", "Stribeck velocity (Eq. 15)",
                    "Table IV (0.001, unit not given; assumed: rad/s)")),
    ("delta", P(1.0, "1", "Stribeck exponent (Eq. 15)", "Table IV")),
    ("T_cmax_rated", P(convert(70.0, "lb.ft", "N.m"), "N.m",
                       "static (breakaway) clutch torque at 24 V",
                       "Table IV and text (70 lb-ft, with V_c = 24 V)")),
    ("T_cslip_rated", P(convert(35.0, "lb.ft", "N.m"), "N.m",
                        "maximum slipping clutch torque at 24 V (check only, not used)",
                        "Table IV (35 lb-ft; the model gives mu_k/mu_s * 70 = 36.2 lb-ft)")),
    ("mu0", P(4.0 * math.pi * 1e-7, "N/A2", "permeability of free space", "Table IV")),
    ("A_p", P(convert(4.43, "in2", "m2"), "m2", "EMA pole face area", "Table IV (4.43 in^2)")),
    ("N_w", P(600.0, "1", "EMA coil windings", "Table IV")),
    ("h0", P(_in(0.005), "m", "nominal air gap (reference only; see h_eff)",
             "Table IV (0.005 in)")),
    ("R_c", P(14.0, "Ohm", "EMA coil resistance", "Table IV")),
    ("V_cmax", P(24.0, "V", "maximum (fully engaged) coil voltage", "Table IV and text")),
    ("I_cmax", D(lambda p: p["V_cmax"] / p["R_c"], "A", "steady coil current at V_cmax",
                 "derived: V_cmax/R_c (Eq. 18) from V_cmax, R_c")),
    ("f_nmax", D(lambda p: p["T_cmax_rated"] / (p["mu_s"] * p["cgeo"]), "N",
                 "normal force at V_cmax, calibrated to the rated static torque",
                 "derived: T_cmax_rated/(mu_s cgeo) (Eq. 17b inverted) from T_cmax_rated, mu_s, "
                 "cgeo")),
    ("h_eff", D(lambda p: math.sqrt(p["mu0"] * p["A_p"] * p["N_w"] ** 2 * p["I_cmax"] ** 2
                                    / (4.0 * p["f_nmax"])), "m",
                "effective (calibrated) fixed air gap of the EMA magnetic circuit",
                "derived: sqrt(mu0 A_p N_w^2 I_cmax^2/(4 f_nmax)) (Eq. 17a solved for the gap) "
                "from mu0, A_p, N_w, I_cmax, f_nmax; Eq. 17 with h0 gives ~24x the rated torque")),
    ("L_c", D(lambda p: p["mu0"] * p["A_p"] * p["N_w"] ** 2 / (2.0 * p["h_eff"]), "H",
              "EMA coil inductance (fixed gap, h_d = 0)",
              "derived: mu0 A_p N_w^2/(2 h_eff) (Eq. 16a, h_d = 0) from mu0, A_p, N_w, h_eff")),
    ("k_fn", D(lambda p: p["mu0"] * p["A_p"] * p["N_w"] ** 2 / (4.0 * p["h_eff"] ** 2), "N/A2",
               "EMA force coefficient: f_n = k_fn I_c^2",
               "derived: mu0 A_p N_w^2/(4 h_eff^2) (Eq. 16b, h_d = 0) from mu0, A_p, N_w, h_eff")),
    # ---- shafts: solid steel, k = G pi d^4/(32 L) ---------------------------------------------
    ("G_steel", P(79.3e9, "Pa", "shear modulus of shaft steel",
                  "assumed: handbook value for steel (project decision)")),
    ("d_mc1", P(_in(0.875), "m", "diameter, bull gear to clutch 1 disk (input shaft)",
                "assumed: fits inside the 1.125 in disk bore (R_d) with a spline hub; "
                "44 MPa shear at the 70 lb-ft clutch capacity")),
    ("L_mc1", P(_in(3.0), "m", "length, bull gear to clutch 1 disk hub",
                "assumed: bull gear hub to the first (top) clutch, ~3 in")),
    ("d_c1c2", P(_in(0.875), "m", "diameter, clutch 1 disk to clutch 2 disk (input shaft)",
                 "assumed: same input shaft as d_mc1")),
    ("L_c1c2", P(_in(4.0), "m", "length, clutch 1 disk hub to clutch 2 disk hub",
                 "assumed: two stacked concentric clutch packs, ~4 in apart")),
    ("d_sl", P(_in(1.0), "m", "diameter, low-speed layshaft (gear 4 to gear 5)",
               "assumed: carries up to ~21 N m in low gear; 1.0 in typical for the 2.1 in gear 5")),
    ("L_sl", P(_in(3.0), "m", "length, gear 4 to gear 5 on the layshaft",
               "assumed: two gear planes ~3 in apart")),
    ("k_mc1", D(lambda p: _shaft(p["G_steel"], p["d_mc1"], p["L_mc1"]), "N.m/rad",
                "torsional stiffness, bull gear to clutch 1 disk",
                "derived: G pi d^4/(32 L) from G_steel, d_mc1, L_mc1")),
    ("k_c1c2", D(lambda p: _shaft(p["G_steel"], p["d_c1c2"], p["L_c1c2"]), "N.m/rad",
                 "torsional stiffness, clutch 1 disk to clutch 2 disk",
                 "derived: G pi d^4/(32 L) from G_steel, d_c1c2, L_c1c2")),
    ("k_sl", D(lambda p: _shaft(p["G_steel"], p["d_sl"], p["L_sl"]), "N.m/rad",
               "torsional stiffness, low-speed layshaft (gear 4 to gear 5)",
               "derived: G pi d^4/(32 L) from G_steel, d_sl, L_sl")),
    ("k_c2L", P(11509.0, "N.m/rad", "torsional stiffness, output shaft (clutch 2 flange to dyno)",
                "Table III (11509 'N-m', read as N m/rad)")),
    ("xi_s", P(1e-5, "s", "proportional structural damping: C = xi_s K", "Eq. 10c")),
    # ---- dynamometer, Eq. 13 ------------------------------------------------------------------
    ("J_L", P(convert(96.06, "ozf.in.s2", "kg.m2"), "kg.m2", "dynamometer (load) inertia",
              "Table III (96.06 oz-in-s^2)")),
    ("T_Lset", P(convert(360.0, "lb.in", "N.m"), "N.m", "dynamometer load torque setting",
                 "Table III (360 lb-in; the text says the dyno was set to 400 lb-in and the torque "
                 "meter read 360-370 lb-in: the measured value is used)")),
    ("V_d", P(1.0, "s/rad", "dynamometer tanh scaling: T_L = T_Lset tanh(V_d Omega_L)",
              "assumed: not given; 1 s/rad makes tanh >= 0.9999 at the 5.2 and 21.3 rad/s "
              "output speeds (constant-torque mode) and smooth through zero")),
    # ---- shift scenario -----------------------------------------------------------------------
    ("t_shift", P(3.0, "s", "start of the clutch voltage cross-ramp", "text (Figs. 9, 10)")),
    ("t_ramp", P(1.0, "s", "duration of the linear cross-ramp (24 V <-> 0 V)",
                 "text (1-sec shift profile)")),
    ("t_end", P(8.0, "s", "end of the simulation", "assumed: as the paper's Figs. 9, 10 (8 s)")),
])
del P, D


def _build(overrides=None) -> "OrderedDict[str, ChariotParameter]":
    overrides = dict(overrides or {})
    unknown = [k for k in overrides if k not in _ENTRIES]
    if unknown:
        msgs = []
        for k in unknown:
            close = difflib.get_close_matches(k, list(_ENTRIES), n=3)
            msgs.append(f"{k!r}" + (f" (did you mean {', '.join(close)}?)" if close else ""))
        raise KeyError(f"unknown Chariot parameter(s): {', '.join(msgs)}; "
                       f"known: {', '.join(_ENTRIES)}")
    values: dict = {}
    table: "OrderedDict[str, ChariotParameter]" = OrderedDict()
    for name, e in _ENTRIES.items():
        if isinstance(e, _Derived):
            par = ChariotParameter(float(e.fn(values)), e.unit, e.description, e.source)
        else:
            par = e
        if name in overrides:
            v = _si(overrides[name], par.unit, name)
            par = replace(par, value=v, source=f"override (default {par.value:.6g}: {par.source})")
        values[name] = par.value
        table[name] = par
    return table


def _si(value, unit, name) -> float:
    """An override value: a number in SI (``unit``) or an object with ``.to(unit)`` (Quantity)."""
    if hasattr(value, "to"):
        value = value.to(unit)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"override {name}: expected a number in {unit} or a Quantity, got "
                        f"{value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"override {name}: value must be finite, got {v}")
    return v


PARAMETERS: "OrderedDict[str, ChariotParameter]" = _build()


def parameter_table(overrides: dict | None = None) -> "OrderedDict[str, ChariotParameter]":
    """The full table (name -> ChariotParameter) with ``overrides`` applied and derived entries
    recomputed from the (overridden) inputs."""
    return _build(overrides)


def chariot_parameters(overrides: dict | None = None) -> dict[str, float]:
    """Name -> SI value. ``overrides``: name -> SI value (or Quantity); unknown names raise
    KeyError listing close matches."""
    return {k: v.value for k, v in _build(overrides).items()}


# ---- reference quantities for checks and docs --------------------------------------------------
def paper_matrices(p: dict | None = None):
    """Mass and stiffness matrices of Eq. 10 in the paper's coordinates (Eq. 9), all clutches
    slipping, with the bull gear inertia counted once: M11 = 2 (J_m + J_g1) + n12^2 J_g2
    (Eq. 10a writes 2 (J_m + J_g1 + n12^2 J_g2)). Returns numpy arrays (M, K); C = xi_s K."""
    import numpy as np
    p = chariot_parameters() if p is None else p
    n12, n34, n56 = p["n12"], p["n34"], p["n56"]
    M = np.diag([2.0 * (p["J_m"] + p["J_g1"]) + n12 ** 2 * p["J_g2"],
                 p["J_cd1"],
                 p["J_cf1"] + p["J_g3"] + n34 ** 2 * p["J_g4"],
                 p["J_cd2"],
                 p["J_cf2"] + p["J_g6"] + p["J_g5"] / n56 ** 2,
                 p["J_L"]])
    k1, k2, k3, k4 = p["k_mc1"], p["k_c1c2"], p["k_sl"], p["k_c2L"]
    K = np.array([
        [k1 * n12 ** 2, k1 * n12, 0, 0, 0, 0],
        [k1 * n12, k1 + k2, 0, -k2, 0, 0],
        [0, 0, k3 * n34 ** 2, 0, -k3 * n34 / n56, 0],
        [0, -k2, 0, k2, 0, 0],
        [0, 0, -k3 * n34 / n56, 0, k4 + k3 / n56 ** 2, -k4],
        [0, 0, 0, 0, -k4, k4],
    ], dtype=float)
    return M, K


def natural_frequencies(p: dict | None = None) -> dict[str, list[float]]:
    """Undamped natural frequencies [Hz] of the mechanical system: 'all slipping' (6 DOF, two
    free chains, two rigid-body modes), 'low gear' (clutch 1 stuck: phi_cd1 = phi_cf1) and
    'high gear' (clutch 2 stuck)."""
    import numpy as np
    M, K = paper_matrices(p)
    I6 = np.eye(6)
    low = I6[:, [0, 1, 3, 4, 5]].copy()
    low[2, 1] = 1.0           # phi_cf1 = phi_cd1
    high = I6[:, [0, 1, 2, 3, 5]].copy()
    high[4, 3] = 1.0          # phi_cf2 = phi_cd2
    out = {}
    for name, T in (("all slipping", I6), ("low gear", low), ("high gear", high)):
        w2 = np.linalg.eigvals(np.linalg.solve(T.T @ M @ T, T.T @ K @ T)).real
        w2 = np.sort(np.where(np.abs(w2) < 1e-6 * np.max(np.abs(w2)), 0.0, w2))
        out[name] = [float(np.sqrt(max(x, 0.0)) / (2.0 * math.pi)) for x in w2]
    return out


def steady_state(p: dict | None = None) -> dict[str, float]:
    """Steady states at Omega_m = Omega_set, from kinematics (Eq. 3) and the power balance
    2 k_mt I_m Omega_m = T_Lset tanh(V_d |Omega_L|) |Omega_L| (no losses at steady state: the open
    clutch carries no force, the dampers no rate):

    output speed [rpm], per-motor current I_m [A], armature voltage V_m = R_m I_m + k_mb Omega_m
    [V] and PID integrator value V_m/kI [rad], in low and high gear."""
    p = chariot_parameters() if p is None else p
    r = {"low": p["n12"] * p["n34"] * p["n56"], "high": p["n12"]}
    w = p["Omega_set"]
    out = {}
    for g, ratio in r.items():
        wL = ratio * w
        TL = p["T_Lset"] * math.tanh(p["V_d"] * wL)
        I = TL * ratio / (2.0 * p["k_mt"])
        V = p["R_m"] * I + p["k_mb"] * w
        out[f"output_speed_rpm_{g}"] = convert(wL, "rad/s", "rpm")
        out[f"output_torque_lbin_{g}"] = convert(TL, "N.m", "lb.in")
        out[f"motor_current_A_{g}"] = I
        out[f"motor_voltage_V_{g}"] = V
        out[f"pid_integral_rad_{g}"] = V / p["kI"]
        out[f"clutch_torque_Nm_{g}"] = TL * (p["n34"] * p["n56"] if g == "low" else 1.0)
    return out


def markdown_table(overrides: dict | None = None) -> str:
    """The parameter table as markdown (name, value, unit, description, source)."""
    rows = ["| name | value | unit | description | source |", "|---|---|---|---|---|"]
    for name, par in _build(overrides).items():
        rows.append(f"| `{name}` | {par.value:.6g} | {par.unit} | {par.description} | "
                    f"{par.source.replace('|', '/')} |")
    return "\n".join(rows) + "\n"


DOC_BEGIN = ("<!-- BEGIN GENERATED PARAMETER TABLE "
             "(python -m gearlib.systems.chariot.parameters --write-docs) -->")
DOC_END = "<!-- END GENERATED PARAMETER TABLE -->"


def _write_docs(path):
    with open(path) as fh:
        text = fh.read()
    a, b = text.index(DOC_BEGIN) + len(DOC_BEGIN), text.index(DOC_END)
    with open(path, "w") as fh:
        fh.write(text[:a] + "\n" + markdown_table() + text[b:])


def _main(argv=None):
    import argparse
    import os
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-docs", action="store_true",
                    help="refresh the generated table in docs/chariot_parameters.md")
    args = ap.parse_args(argv)
    if args.write_docs:
        path = os.path.join(os.path.dirname(__file__), "..", "..", "docs", "chariot_parameters.md")
        _write_docs(os.path.normpath(path))
        print(f"updated {os.path.normpath(path)}")
        return
    print(markdown_table())
    for k, f in natural_frequencies().items():
        print(f"natural frequencies, {k}: " + ", ".join(f"{x:.1f}" for x in f) + " Hz")
    for k, v in steady_state().items():
        print(f"{k} = {v:.6g}")
    p = chariot_parameters()
    print(f"h_eff/h0 = {p['h_eff'] / p['h0']:.3f}, L_c/R_c = {p['L_c'] / p['R_c']:.4f} s, "
          f"Eq. 17 torque with h0 = "
          f"{p['mu_s'] * p['cgeo'] * p['k_fn'] * (p['h_eff'] / p['h0']) ** 2 * p['I_cmax'] ** 2:.1f} N m")


if __name__ == "__main__":
    _main()

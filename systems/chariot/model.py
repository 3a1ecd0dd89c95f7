"""The NASA Chariot two-speed gearbox (paper Figs. 3, 4, 6), composed from library components.

Drive: two DC motors (Table II), each with its own PID speed controller (Eq. 12) and pinion
(gear 1), meshing with the bull gear (gear 2). Input shaft ``shaft_mc1`` to the low-speed clutch
disk ``cd1``, shaft ``shaft_c1c2`` to the high-speed clutch disk ``cd2``. Low path: clutch 1
flange ``cf1`` carries gear 3, mesh 3-4, layshaft ``shaft_sl`` (gear 4 to gear 5), mesh 5-6; gear 6
sits on the clutch 2 flange ``cf2``, which drives the output shaft ``shaft_c2L`` to the
dynamometer inertia ``load`` with the tanh dynamometer (Eq. 13). Each clutch is a Stribeck
stick-slip ``Clutch`` (Eqs. 14, 15) with ``flange_a`` on the disk and ``flange_b`` on the flange
side, pressed by an EMA coil (Eqs. 16-18) fed by a voltage schedule. Shaft damping is
proportional, ``d = xi_s k`` (Eq. 10c). External meshes reverse the direction (Eq. 1).

Every number comes from :mod:`.parameters` (with its source); all of them are model-level
parameters, so ``--set NAME=VALUE`` and sensitivities use the table's names.
"""
from __future__ import annotations

from gearlib import Model
from gearlib.components.actuators import ElectromagneticActuator
from gearlib.components.blocks import PID, Constant, TimeTable
from gearlib.components.electrical import DCMotor, Ground, SignalVoltage
from gearlib.components.friction import Clutch
from gearlib.components.loads import TanhDynamometer
from gearlib.components.rotational import IdealGear, Inertia, SpeedSensor, SpringDamper

from .parameters import parameter_table

#: table entries the model uses directly (the others are inputs of derived entries)
MODEL_PARAMETERS = [
    "J_m", "R_m", "L_m", "k_mb", "k_mt", "V_m_max", "kp", "kI", "kd", "Omega_set",
    "Z1", "Z2", "Z3", "Z4", "Z5", "Z6",
    "J_g1", "J_g2", "J_g3", "J_g4", "J_g5", "J_g6", "J_cd1", "J_cf1", "J_cd2", "J_cf2", "J_L",
    "R_o", "R_d", "N_d", "mu_s", "mu_k", "Omega_stb", "delta",
    "mu0", "A_p", "N_w", "h_eff", "R_c",
    "k_mc1", "k_c1c2", "k_sl", "k_c2L", "xi_s", "T_Lset", "V_d", "t_shift", "t_ramp",
]

#: the clutch voltage schedule (scenario values; the upshift is the default)
SCHEDULE = {
    "V_low_0": (24.0, "low-speed clutch voltage before the shift"),
    "V_low_1": (0.0, "low-speed clutch voltage after the shift"),
    "V_high_0": (0.0, "high-speed clutch voltage before the shift"),
    "V_high_1": (24.0, "high-speed clutch voltage after the shift"),
}

MOTORS = (1, 2)

#: sources of the settings the model makes on its components (the table's entries have theirs)
COMPONENT_SOURCES = {
    **{f"V_{side}_{k}": "the paper's schedule (Figs. 9, 10): 24 V <-> 0 V, set by the scenario"
       for side in ("low", "high") for k in (0, 1)},
    **{f"pid{k}.Tf": "Eq. 12b: an ideal derivative (no filter)" for k in MOTORS},
    **{f"pid{k}.I_start": "overridden by the scenario's steady start (its integral term)"
       for k in MOTORS},
    **{f"{s}.phi_rel0": "Eq. 10: the shaft torque is k times the twist" for s in
       ("shaft_mc1", "shaft_c1c2", "shaft_sl", "shaft_c2L")},
    **{f"{c}.peak": "Eq. 15: the static friction is mu_s (no separate breakaway peak)"
       for c in ("clutch_low", "clutch_high")},
    **{f"{c}.fn_max": "assumed: the nominal normal force of the event tolerances, near f_nmax "
                      "(2410 N; see build)" for c in ("clutch_low", "clutch_high")},
    **{f"coil_{side}.{n}": "Eq. 16 with the calibrated effective gap h_eff: no dynamic gap or "
                           "separator spring" for side in ("low", "high")
       for n in ("N_d", "h_d", "k_s")},
}


def build(overrides=None, schedule=None):
    """The Chariot gearbox model. ``overrides``: {table name: SI value}; ``schedule``: optional
    {"low": (times, values), "high": (times, values)} of free voltage knots (for optimisation)
    instead of the paper's linear cross-ramp."""
    m, P = model_parameters("chariot", overrides)
    drive(m, P)
    gearbox(m, P)
    m.load = Inertia(J=P["J_L"])
    m.dyno = TanhDynamometer(T_set=P["T_Lset"], V_d=P["V_d"])
    clutches(m, P)
    m.connect(m.shaft_c2L.flange_b, m.load.flange_a)
    m.connect(m.load.flange_b, m.dyno.flange)
    coils(m, P, schedule)
    return m


def model_parameters(name, overrides=None, names=MODEL_PARAMETERS):
    """A Model ``name`` with the table entries ``names`` (and the voltage schedule) as its
    parameters: ``(model, {name: parameter})``."""
    table = parameter_table(overrides)
    m = Model(name)
    P = {}
    for n in names:
        e = table[n]
        P[n] = m.parameter(n, e.value, e.unit, e.description)
    for n, (value, desc) in SCHEDULE.items():
        P[n] = m.parameter(n, value, "V", desc + " (scenario)")
    return m, P


def drive(m, P, setpoint=None):
    """Two motors with PID speed control, their pinions on the bull gear; the speed set point
    ``m.setpoint`` is ``setpoint`` (a signal source) or the constant ``Omega_set``."""
    m.ground = Ground()
    m.setpoint = Constant(k=P["Omega_set"]) if setpoint is None else setpoint
    m.bull = Inertia(J=P["J_g2"])
    for k in MOTORS:
        motor = m.add(f"motor{k}", DCMotor(R=P["R_m"], L=P["L_m"], k_emf=P["k_mb"], k_t=P["k_mt"],
                                           J=P["J_m"]))
        pinion = m.add(f"pinion{k}", Inertia(J=P["J_g1"]))
        mesh = m.add(f"mesh12_{k}", IdealGear(ratio=-P["Z2"] / P["Z1"]))
        sensor = m.add(f"speed{k}", SpeedSensor())
        pid = m.add(f"pid{k}", PID(kp=P["kp"], kI=P["kI"], kd=P["kd"], u_max=P["V_m_max"],
                                   u_min=-P["V_m_max"]))
        supply = m.add(f"supply{k}", SignalVoltage())
        m.connect(motor.flange, pinion.flange_a)
        m.connect(pinion.flange_b, mesh.flange_a)
        m.connect(mesh.flange_b, m.bull.flange_a)
        m.connect(motor.flange, sensor.flange)
        m.connect(m.setpoint.y, pid.u_s)
        m.connect(sensor.w, pid.u_m)
        m.connect(pid.y, supply.v_in)
        m.connect(supply.p, motor.p)
        m.connect(motor.n, supply.n)
        m.connect(supply.n, m.ground.p)


def gearbox(m, P):
    """The gearbox's shafts, disks, flanges and gears, from the bull gear to the output shaft
    ``shaft_c2L`` (whose flange_b the caller connects)."""
    def shaft(name, k):
        return m.add(name, SpringDamper(c=P[k], d=P["xi_s"] * P[k]))

    shaft("shaft_mc1", "k_mc1")
    m.cd1 = Inertia(J=P["J_cd1"])
    shaft("shaft_c1c2", "k_c1c2")
    m.cd2 = Inertia(J=P["J_cd2"])
    m.cf1 = Inertia(J=P["J_cf1"])
    m.gear3 = Inertia(J=P["J_g3"])
    m.mesh34 = IdealGear(ratio=-P["Z4"] / P["Z3"])
    m.gear4 = Inertia(J=P["J_g4"])
    shaft("shaft_sl", "k_sl")
    m.gear5 = Inertia(J=P["J_g5"])
    m.mesh56 = IdealGear(ratio=-P["Z6"] / P["Z5"])
    m.gear6 = Inertia(J=P["J_g6"])
    m.cf2 = Inertia(J=P["J_cf2"])
    shaft("shaft_c2L", "k_c2L")


def clutches(m, P, heat_ports=False):
    """The two Stribeck clutches and the gearbox's connections; with ``heat_ports`` each
    clutch's loss leaves through its ``heat_port`` (the caller connects them)."""
    # fn_max is only the nominal normal force of the event tolerances here (the force is the
    # coil's, "absolute"). 2500 N: assumed, a round value near f_nmax (2410 N, the force at
    # V_cmax derived from Table IV). It sets when the engagement is detected (f_n ~ t^4 crossing
    # 2e-10 of it): with f_nmax itself the largest switch-time difference to the SciPy baseline
    # grew from ~9e-5 s to 1.005e-4 s, past tests/test_chariot.py's 1e-4 s.
    for name in ("clutch_low", "clutch_high"):
        m.add(name, Clutch(mu_k=P["mu_k"], mu_s=P["mu_s"], w_stb=P["Omega_stb"], delta=P["delta"],
                           n_disks=P["N_d"], r_outer=P["R_o"], r_inner=P["R_d"],
                           normal_force="absolute", fn_max=2500.0, w_nominal=1.0,
                           **({"use_heat_port": True} if heat_ports else {})))
    c = m.connect
    c(m.bull.flange_b, m.shaft_mc1.flange_a)
    c(m.shaft_mc1.flange_b, m.cd1.flange_a)
    c(m.cd1.flange_b, m.shaft_c1c2.flange_a)
    c(m.shaft_c1c2.flange_b, m.cd2.flange_a)
    c(m.cd1.flange_b, m.clutch_low.flange_a)
    c(m.clutch_low.flange_b, m.cf1.flange_a)
    c(m.cf1.flange_b, m.gear3.flange_a)
    c(m.gear3.flange_b, m.mesh34.flange_a)
    c(m.mesh34.flange_b, m.gear4.flange_a)
    c(m.gear4.flange_b, m.shaft_sl.flange_a)
    c(m.shaft_sl.flange_b, m.gear5.flange_a)
    c(m.gear5.flange_b, m.mesh56.flange_a)
    c(m.mesh56.flange_b, m.gear6.flange_a)
    c(m.gear6.flange_b, m.cf2.flange_a)
    c(m.cd2.flange_b, m.clutch_high.flange_a)
    c(m.clutch_high.flange_b, m.cf2.flange_b)
    c(m.cf2.flange_b, m.shaft_c2L.flange_a)


def coils(m, P, schedule=None):
    """The clutch coils and their voltage schedules (the paper's cross-ramp at ``t_shift``,
    ``schedule``'s knots, or with ``schedule="controls"`` a ``Constant`` block each, whose ``k``
    an optimal control problem makes time-varying, :mod:`gearlib.ocp`)."""
    c = m.connect
    for side, clutch in (("low", m.clutch_low), ("high", m.clutch_high)):
        if schedule == "controls":
            tt = Constant(k=SCHEDULE[f"V_{side}_0"][0])
        elif schedule is None:
            tt = TimeTable(times=[P["t_shift"], P["t_shift"] + P["t_ramp"]],
                           values=[P[f"V_{side}_0"], P[f"V_{side}_1"]])
        else:
            times, values = schedule[side]
            tt = TimeTable(times=list(times), values=list(values))
        src = m.add(f"v_{side}", tt)
        supply = m.add(f"coil_supply_{side}", SignalVoltage())
        coil = m.add(f"coil_{side}", ElectromagneticActuator(
            A_p=P["A_p"], N_w=P["N_w"], h0=P["h_eff"], R_c=P["R_c"], mu0=P["mu0"]))
        c(src.y, supply.v_in)
        c(supply.p, coil.p)
        c(coil.n, supply.n)
        c(supply.n, m.ground.p)
        c(coil.fn, clutch.fn_in)

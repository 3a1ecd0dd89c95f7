"""The thermal domain (Modelica.Thermal.HeatTransfer) and the heat ports of lossy elements.

Closed forms: a capacitor cooling through a conductor to a fixed temperature, two capacitors
equalising through a conductor, the heat of a clutch lock-up (the kinetic energy lost by two
inertias locking, ``J1 J2 (w1 - w2)^2 / (2 (J1 + J2))``). Every lossy element built with
``use_heat_port=True`` moves exactly as without the port and puts into a heat capacitor the
energy it dissipates without it; the energy audit closes with heat in the model. The MSL example
Rotational.Examples.EddyCurrentBrake against its reference result (skipped without the shared
data). Malformed thermal models fail with errors that say what to change.

Tolerances: IDAS at local relative tolerance ``RTOL = 1e-10``. What a closed form is compared
with is a state (or an integral of the audit) whose global error is a multiple of ``RTOL``
times the scale of the quantity; the bounds are ``MARGIN RTOL`` times that scale, with
``MARGIN`` the multiple given at each test (1e4, the energy audit's bound of test_balances.py,
unless the test says otherwise), well above the measured errors and far below what a wrong sign,
a lost loss or a wrong time constant produces.
"""
import os
import sys

import numpy as np
import pytest

import gearlib
from gearlib import ConnectorError, Model, ParameterError, StructureError
from gearlib.components.backlash import ElastoBacklash
from gearlib.components.blocks import Constant, Ramp, Sine
from gearlib.components.electrical import ConstantVoltage, Ground, Inductor, Resistor
from gearlib.components.friction import STUCK, BearingFriction, Brake, Clutch, OneWayClutch
from gearlib.components.loads import EddyCurrentBrake
from gearlib.components.lossy_gear import LossyGear
from gearlib.components.rotational import Damper, Inertia, SpringDamper, Torque
from gearlib.components.sources import EddyCurrentTorque
from gearlib.components.thermal import (Convection, FixedTemperature, HeatCapacitor,
                                        HeatFlowSensor, PrescribedHeatFlow,
                                        PrescribedTemperature, TemperatureSensor,
                                        ThermalConductor, from_degC, to_degC)
from gearlib.components import translational as tr

sys.path.insert(0, os.path.dirname(__file__))  # tests/reference.py
import reference  # noqa: E402
from energy import audit  # noqa: E402  (tests/energy.py)

RTOL, ATOL = 1e-10, 1e-12
MARGIN = 1e4


def run(model, t_end, dt=1e-3, **kw):
    sim = gearlib.Simulator(model, rtol=RTOL, atol=ATOL, energy=True, dt=dt, **kw)
    res = sim.run(t_end)
    assert res.complete, res.message
    return res


# ---- closed forms ----------------------------------------------------------------------------
def test_capacitor_cools_through_a_conductor_with_time_constant_C_over_G():
    """``T = T_a + (T0 - T_a) exp(-t G / C)``; the heat that leaves through the FixedTemperature
    is the audit's dissipated energy, ``C (T0 - T)``; the HeatFlowSensor reads ``G (T -
    T_a)``, the TemperatureSensor ``T``. Bound: 1e3 RTOL of the temperature (measured ~2e-10 of
    it)."""
    C, G, T0, Ta = 10.0, 2.0, 400.0, 300.0
    m = Model("cooling")
    m.cap = HeatCapacitor(C=C, T0=T0)
    m.sensor = HeatFlowSensor()
    m.G = ThermalConductor(G=G)
    m.amb = FixedTemperature(T=Ta)
    m.thermometer = TemperatureSensor()
    m.connect(m.cap.port, m.sensor.port_a)
    m.connect(m.sensor.port_b, m.G.port_a)
    m.connect(m.G.port_b, m.amb.port)
    m.connect(m.thermometer.port, m.cap.port)
    t_end = 5 * C / G
    res = run(m, t_end, dt=0.05)
    t, T = res.time, res["cap.T"]
    bound = 1e3 * RTOL * T0
    assert np.max(np.abs(T - (Ta + (T0 - Ta) * np.exp(-t * G / C)))) < bound
    assert np.max(np.abs(res["thermometer.T"] - T)) == 0.0
    assert np.max(np.abs(res["sensor.Q_flow"] - G * (T - Ta))) < G * bound
    assert T[-1] - Ta < 0.01 * (T0 - Ta)  # it did cool (5 time constants)
    np.testing.assert_allclose(res["energy.dissipated"], C * (T0 - T), rtol=0,
                               atol=MARGIN * RTOL * C * (T0 - Ta))
    err, scale = audit(res)
    assert err <= MARGIN * RTOL * scale


def test_two_capacitors_equalise_with_the_series_time_constant():
    """Two capacitors through a conductor: the equilibrium is the capacity-weighted mean
    ``(C1 T1 + C2 T2) / (C1 + C2)``, the difference decays as ``exp(-t / tau)``, ``tau = C1 C2 /
    (G (C1 + C2))``, and the total internal energy is constant (nothing supplied, nothing
    dissipated). Bound 1e3 RTOL of the temperatures."""
    C1, C2, G, T1, T2 = 3.0, 7.0, 0.5, 500.0, 290.0
    m = Model("equalise")
    m.hot = HeatCapacitor(C=C1, T0=T1)
    m.cold = HeatCapacitor(C=C2, T0=T2)
    m.G = ThermalConductor(G=G)
    m.connect(m.hot.port, m.G.port_a)
    m.connect(m.G.port_b, m.cold.port)
    tau = C1 * C2 / (G * (C1 + C2))
    res = run(m, 6 * tau, dt=0.01)
    t = res.time
    T_eq = (C1 * T1 + C2 * T2) / (C1 + C2)
    bound = 1e3 * RTOL * T1
    diff = res["hot.T"] - res["cold.T"]
    assert np.max(np.abs(diff - (T1 - T2) * np.exp(-t / tau))) < bound
    mean = (C1 * res["hot.T"] + C2 * res["cold.T"]) / (C1 + C2)
    assert np.max(np.abs(mean - T_eq)) < bound
    assert abs(res["hot.T"][-1] - T_eq) < 0.01 * (T1 - T2)
    assert np.max(np.abs(res["energy.stored"])) < MARGIN * RTOL * C1 * (T1 - T2)
    assert np.max(np.abs(res["G.Q_flow"] - G * diff)) < G * bound


def clutch_into_capacitor(use_heat_port=True, J1=2.0, J2=3.0, w1=60.0, w2=-20.0, C=5.0,
                          T0=300.0):
    m = Model("lockup")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=w1)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=w2)
    m.clutch = Clutch(mu_k=0.4, cgeo=0.1, fn_max=1500.0, use_heat_port=use_heat_port)
    m.fn = Constant(k=1.0)
    m.connect(m.J1.flange_b, m.clutch.flange_a)
    m.connect(m.clutch.flange_b, m.J2.flange_a)
    m.connect(m.fn.y, m.clutch.f_normalized)
    if use_heat_port:
        m.cap = HeatCapacitor(C=C, T0=T0)
        m.connect(m.clutch.heat_port, m.cap.port)
    return m


def test_clutch_lock_up_heats_the_capacitor_by_the_kinetic_energy_lost():
    """Two inertias locking through a clutch lose ``J1 J2 (w1 - w2)^2 / (2 (J1 + J2))`` of
    kinetic energy (momentum is conserved, the common speed is ``(J1 w1 + J2 w2) / (J1 + J2)``);
    with the heat port all of it reaches the capacitor: ``T - T0 = dE / C``, to 1e-9 of the
    rise at RTOL = 1e-10 (10 RTOL). The audit dissipates nothing: the heat is stored."""
    J1, J2, w1, w2, C, T0 = 2.0, 3.0, 60.0, -20.0, 5.0, 300.0
    res = run(clutch_into_capacitor(True, J1, J2, w1, w2, C, T0), 2.0)
    dE = J1 * J2 * (w1 - w2) ** 2 / (2 * (J1 + J2))
    w_common = (J1 * w1 + J2 * w2) / (J1 + J2)
    assert res["clutch.mode"][-1] == STUCK
    assert abs(res["J1.w"][-1] - w_common) < 1e-9 * abs(w1 - w2)
    rise = res["cap.T"][-1] - T0
    assert abs(rise - dE / C) <= 1e-9 * (dE / C)
    # the loss left through the port: heat_port.Q_flow = -loss_power, loss_power = tau w_rel
    np.testing.assert_array_equal(res["clutch.heat_port.Q_flow"], -res["clutch.loss_power"])
    loss = res["clutch.loss_power"]
    assert np.min(loss) >= -MARGIN * RTOL * np.max(loss)  # >= 0 up to the event location
    assert np.max(np.abs(loss[res["clutch.mode"] == STUCK])) == 0.0
    assert np.max(np.abs(res["energy.dissipated"])) == 0.0
    err, scale = audit(res)
    assert err <= MARGIN * RTOL * scale


# ---- every lossy element: the same motion, its loss in the capacitor -------------------------
def _capacitor(m, element, C=2.0):
    m.cap = HeatCapacitor(C=C, T0=from_degC(20.0))
    m.connect(element.heat_port, m.cap.port)


def _two_inertias(m, element, w1=30.0, w2=-10.0):
    m.J1 = Inertia(J=1.5, phi0=0.0, w0=w1)
    m.J2 = Inertia(J=0.5, phi0=0.0, w0=w2)
    m.connect(m.J1.flange_b, element.flange_a)
    m.connect(element.flange_b, m.J2.flange_a)


def _normal_force(m, element):
    m.fn = Constant(k=1.0)
    m.connect(m.fn.y, element.f_normalized)


def m_clutch(hp):
    m = Model("clutch")
    m.el = Clutch(mu_k=0.3, mu_s=0.4, w_stb=2.0, cgeo=0.1, fn_max=300.0, use_heat_port=hp)
    _two_inertias(m, m.el)
    _normal_force(m, m.el)
    return m


def m_brake(hp):
    m = Model("brake")
    m.el = Brake(mu_k=0.3, cgeo=0.1, fn_max=500.0, use_heat_port=hp)
    m.J = Inertia(J=2.0, phi0=0.0, w0=25.0)
    m.connect(m.J.flange_b, m.el.flange_a)
    _normal_force(m, m.el)
    return m


def m_one_way_clutch(hp):
    m = Model("owc")
    m.el = OneWayClutch(mu_k=0.3, cgeo=0.1, fn_max=200.0, use_heat_port=hp)
    _two_inertias(m, m.el, w1=-5.0, w2=20.0)  # slip w2 - w1 >= 0: sliding forward, then locks
    _normal_force(m, m.el)
    return m


def m_bearing(hp):
    m = Model("bearing")
    m.el = BearingFriction(tau_pos=((0.0, 2.0), (10.0, 4.0)), use_heat_port=hp)
    m.J = Inertia(J=1.0, phi0=0.0, w0=15.0)
    m.connect(m.J.flange_b, m.el.flange_a)
    return m


def m_lossy_gear(hp):
    m = Model("gear")
    m.src = Torque()
    m.drive = Sine(amplitude=20.0, f=1.0, offset=5.0)
    m.J1 = Inertia(J=0.2, phi0=0.0, w0=0.0)
    m.el = LossyGear(ratio=3.0, loss_table=((0.0, 0.9, 0.85, 0.3, 0.2),), use_heat_port=hp)
    m.J2 = Inertia(J=2.0, phi0=0.0)
    m.connect(m.drive.y, m.src.tau)
    m.connect(m.src.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.el.flange_a)
    m.connect(m.el.flange_b, m.J2.flange_a)
    return m


def m_damper(hp):
    m = Model("damper")
    m.el = Damper(d=0.8, use_heat_port=hp)
    _two_inertias(m, m.el)
    return m


def m_spring_damper(hp):
    m = Model("spring_damper")
    m.el = SpringDamper(c=200.0, d=1.5, use_heat_port=hp)
    _two_inertias(m, m.el)
    return m


def m_backlash(hp):
    m = Model("backlash")
    m.el = ElastoBacklash(c=1e3, d=5.0, b=0.1, use_heat_port=hp)
    _two_inertias(m, m.el)
    return m


def m_resistor(hp):
    m = Model("circuit")
    m.V = ConstantVoltage(V=12.0)
    m.el = Resistor(R=2.0, use_heat_port=hp)
    m.L = Inductor(L=0.5, i0=0.0)
    m.gnd = Ground()
    m.connect(m.V.p, m.el.p)
    m.connect(m.el.n, m.L.p)
    m.connect(m.L.n, m.V.n)
    m.connect(m.V.n, m.gnd.p)
    return m


def m_eddy_brake(hp):
    m = Model("eddy_brake")
    m.el = EddyCurrentBrake(tau_nom=10.0, w_nom=5.0, use_heat_port=hp)
    m.J = Inertia(J=1.0, phi0=0.0, w0=20.0)
    m.connect(m.J.flange_b, m.el.flange)
    return m


def m_eddy_torque(hp):
    m = Model("eddy_torque")
    m.el = EddyCurrentTorque(tau_nominal=10.0, w_nominal=5.0, use_heat_port=hp)
    m.J = Inertia(J=1.0, phi0=0.0, w0=20.0)
    m.connect(m.J.flange_b, m.el.flange)
    return m


def _two_masses(m, element):
    m.M1 = tr.Mass(m=2.0, s0=0.0, v0=3.0)
    m.M2 = tr.Mass(m=1.0, s0=0.0, v0=-1.0)
    m.connect(m.M1.flange_b, element.flange_a)
    m.connect(element.flange_b, m.M2.flange_a)


def m_trans_damper(hp):
    m = Model("trans_damper")
    m.el = tr.Damper(d=4.0, use_heat_port=hp)
    _two_masses(m, m.el)
    return m


def m_trans_spring_damper(hp):
    m = Model("trans_spring_damper")
    m.el = tr.SpringDamper(c=300.0, d=2.0, use_heat_port=hp)
    _two_masses(m, m.el)
    return m


def m_road_load(hp):
    m = Model("road")
    m.car = tr.Mass(m=1200.0, s0=0.0, v0=20.0)
    m.el = tr.RoadLoad(m_vehicle=1200.0, grade=0.02, use_heat_port=hp)
    m.connect(m.car.flange_b, m.el.flange)
    return m


ELEMENTS = {"Clutch": (m_clutch, 1.0), "Brake": (m_brake, 2.0),
            "OneWayClutch": (m_one_way_clutch, 1.0), "BearingFriction": (m_bearing, 2.0),
            "LossyGear": (m_lossy_gear, 2.0), "Damper": (m_damper, 2.0),
            "SpringDamper": (m_spring_damper, 1.0), "ElastoBacklash": (m_backlash, 1.0),
            "Resistor": (m_resistor, 1.0), "EddyCurrentBrake": (m_eddy_brake, 1.0),
            "EddyCurrentTorque": (m_eddy_torque, 1.0),
            "translational.Damper": (m_trans_damper, 1.0),
            "translational.SpringDamper": (m_trans_spring_damper, 1.0),
            "RoadLoad": (m_road_load, 10.0)}


@pytest.mark.parametrize("kind", list(ELEMENTS))
def test_a_lossy_element_puts_its_loss_into_the_heat_port(kind):
    """With ``use_heat_port=True`` into a capacitor (temperature-independent laws: the port
    does not feed back), the element moves as without the port, and the capacitor's heat
    ``C (T - T0)`` is what the element dissipates without it (the audit's dissipated energy of
    that run); the audit then dissipates nothing and closes. Bounds MARGIN RTOL of the energy
    throughput and of each trajectory's range."""
    build, t_end = ELEMENTS[kind]
    plain = run(build(False), t_end)
    m = build(True)
    C = 2.0
    _capacitor(m, m.el, C)
    hot = run(m, t_end)
    D = plain["energy.dissipated"]
    assert D[-1] > 0.1 * np.max(np.abs(plain["energy.stored"]))  # a lossy run
    _, scale = audit(plain)
    heat = C * (hot["cap.T"] - hot["cap.T"][0])
    assert np.max(np.abs(heat - D)) <= MARGIN * RTOL * scale
    np.testing.assert_array_equal(hot["el.heat_port.Q_flow"], -hot["el.loss_power"])
    assert np.max(np.abs(hot["energy.dissipated"])) == 0.0
    err, scale_hot = audit(hot)
    assert err <= MARGIN * RTOL * scale_hot
    for name in plain.names:
        if name.startswith("energy.") or name not in hot.names:
            continue
        a, b = plain[name], hot[name]
        if a.dtype.kind != "f":
            continue
        assert np.max(np.abs(a - b)) <= MARGIN * RTOL * max(1.0, np.ptp(a)), name


def test_energy_audit_closes_with_a_thermal_network_exchanging_heat_with_the_ambient():
    """A sine torque through a lossy gear, a spring-damper and a clutch into a brake, every
    loss into the thermal network: the gear and the brake heat one capacitor, the clutch and the
    damper another, the two joined by a conductor, cooled by convection (Gc from a signal) to a
    FixedTemperature and heated by a PrescribedHeatFlow with MSL's temperature coefficient. The
    audit ``E - E0 = supplied - dissipated`` (kinetic, spring and internal energy; the torque and
    the heat source supplied; the heat into the ambient dissipated) closes to MARGIN RTOL of the
    throughput, and the ambient takes a sizeable share."""
    m = Model("drivetrain_heat")
    m.src = Torque()
    # the drive does not reverse: the gear's driving side stays flange_a (a reversal inside a
    # rolling mode is a kink of the mesh loss, without an event, that is a LossyGear matter)
    m.drive = Sine(amplitude=20.0, f=0.5, offset=30.0)
    m.J1 = Inertia(J=0.3, phi0=0.0, w0=0.0)
    m.gear = LossyGear(ratio=2.0, loss_table=((0.0, 0.92, 0.9, 0.2, 0.1),), use_heat_port=True)
    m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.shaft = SpringDamper(c=500.0, d=2.0, use_heat_port=True)
    m.J3 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.clutch = Clutch(mu_k=0.3, cgeo=0.1, fn_max=200.0, use_heat_port=True)
    m.J4 = Inertia(J=2.0, phi0=0.0, w0=0.0)
    m.brake = Brake(mu_k=0.3, cgeo=0.1, fn_max=50.0, use_heat_port=True)
    m.one = Constant(k=1.0)
    for a, b in [(m.drive.y, m.src.tau), (m.src.flange, m.J1.flange_a),
                 (m.J1.flange_b, m.gear.flange_a), (m.gear.flange_b, m.J2.flange_a),
                 (m.J2.flange_b, m.shaft.flange_a), (m.shaft.flange_b, m.J3.flange_a),
                 (m.J3.flange_b, m.clutch.flange_a), (m.clutch.flange_b, m.J4.flange_a),
                 (m.J4.flange_b, m.brake.flange_a), (m.one.y, m.clutch.f_normalized),
                 (m.one.y, m.brake.f_normalized)]:
        m.connect(a, b)
    m.housing = HeatCapacitor(C=50.0, T0=from_degC(60.0))
    m.disks = HeatCapacitor(C=5.0, T0=from_degC(20.0))
    m.wall = ThermalConductor(G=3.0)
    m.air = Convection()
    m.gc = Constant(k=20.0)
    m.ambient = FixedTemperature(T=from_degC(25.0))
    m.heater = PrescribedHeatFlow(alpha=0.01)
    m.q = Constant(k=20.0)
    for a, b in [(m.gear.heat_port, m.housing.port), (m.brake.heat_port, m.housing.port),
                 (m.clutch.heat_port, m.disks.port), (m.shaft.heat_port, m.disks.port),
                 (m.disks.port, m.wall.port_a), (m.wall.port_b, m.housing.port),
                 (m.housing.port, m.air.solid), (m.air.fluid, m.ambient.port),
                 (m.gc.y, m.air.Gc), (m.q.y, m.heater.Q_flow), (m.heater.port, m.disks.port)]:
        m.connect(a, b)
    res = run(m, 4.0)
    err, scale = audit(res)
    assert err <= MARGIN * RTOL * scale
    D = res["energy.dissipated"]
    assert np.max(np.abs(D)) > 0.05 * scale  # heat exchanged with the ambient
    for el in ("gear", "shaft", "clutch", "brake"):
        assert np.max(res[f"{el}.loss_power"]) > 0, el
    # the heater: port.Q_flow = -Q (1 + alpha (T - T_ref))
    T = res["disks.T"]
    np.testing.assert_allclose(-res["heater.port.Q_flow"], 20.0 * (1 + 0.01 * (T - 293.15)),
                               rtol=1e-12)
    assert abs(to_degC(from_degC(25.0)) - 25.0) < 1e-12


# ---- the MSL example -------------------------------------------------------------------------
def msl_eddy_current_brake():
    """Modelica.Mechanics.Rotational.Examples.EddyCurrentBrake: an inertia (J = 1, w = 20
    rad/s) braked by an eddy current torque (tau_nominal = 100, w_nominal = 10, excitation
    ramped 0 -> 1 over 0.1 s from t = 0.1 s, copper's temperature coefficient) whose loss heats
    an adiabatic capacitor (C = 1 J/K from 293.15 K)."""
    m = Model("EddyCurrentBrake")
    m.eddyCurrentTorque = EddyCurrentTorque(use_excitation_input=True, tau_nominal=100.0,
                                            w_nominal=10.0, alpha20=3.92e-3, T_ref=293.15,
                                            use_heat_port=True)
    m.inertia = Inertia(J=1.0, phi0=0.0, w0=20.0)
    m.heatCapacitor = HeatCapacitor(C=1.0, T0=293.15)
    m.ramp = Ramp(height=1.0, duration=0.1, offset=0.0, start_time=0.1)
    m.connect(m.eddyCurrentTorque.flange, m.inertia.flange_a)
    m.connect(m.eddyCurrentTorque.heat_port, m.heatCapacitor.port)
    m.connect(m.ramp.y, m.eddyCurrentTorque.excitation)
    return m


def test_msl_eddy_current_brake_within_the_msl_tube():
    """The loss power, the inertia's angle and the capacitor's temperature inside the MSL tube
    (2e-3 of max(1, range)); the heat equals the kinetic energy lost, ``C (T - T0) = J (w0^2 -
    w^2) / 2`` (adiabatic), and the audit closes."""
    ref = np.genfromtxt(reference.require("msl/EddyCurrentBrake/EddyCurrentBrake.csv"),
                        delimiter=",", names=True)
    tcol = ref.dtype.names[0]  # "Time"
    ref = ref[np.r_[np.diff(ref[tcol]) > 0, True]]  # events stored twice: keep the value after
    res = run(msl_eddy_current_brake(), 1.0)
    for name, col in {"eddyCurrentTorque.loss_power": "eddyCurrentTorquelossPower",
                      "inertia.phi": "inertiaphi", "heatCapacitor.T": "heatCapacitorT"}.items():
        ours = np.array([res.at(name, t) for t in ref[tcol]])
        tube = 2e-3 * max(1.0, np.ptp(ref[col]))
        err = np.max(np.abs(ours - ref[col]))
        assert err < tube, f"{name}: {err:.3g} outside the MSL tube {tube:.3g}"
    heat = 1.0 * (res["heatCapacitor.T"] - 293.15)
    kinetic = 0.5 * 1.0 * (20.0 ** 2 - res["inertia.w"] ** 2)
    assert np.max(np.abs(heat - kinetic)) <= MARGIN * RTOL * 200.0
    err, scale = audit(res)
    assert err <= MARGIN * RTOL * scale


def test_eddy_current_torque_peak_moves_with_the_disc_temperature():
    """MSL's temperature dependence: at a fixed disc temperature ``T`` the peak torque is
    reached at ``w_nominal (1 + alpha (T - T_ref))``, ``alpha = alpha20 / (1 + alpha20 (T_ref -
    293.15))``, and the torque scales with the excitation squared."""
    alpha20, T_ref, T, w_nom, tau_nom, e = 3.92e-3, 300.0, 380.0, 10.0, 50.0, 0.7
    alpha = alpha20 / (1 + alpha20 * (T_ref - 293.15))
    w_peak = w_nom * (1 + alpha * (T - T_ref))
    m = Model("eddy_T")
    m.el = EddyCurrentTorque(tau_nominal=tau_nom, w_nominal=w_nom, alpha20=alpha20, T_ref=T_ref,
                             T=T, constant_excitation=e)
    m.J = Inertia(J=1.0, phi0=0.0, w0=3 * w_peak)
    m.connect(m.J.flange_b, m.el.flange)
    res = run(m, 2.0)
    w, tau = res["el.w"], res["el.tau"]
    x = w / w_peak
    np.testing.assert_allclose(tau, 2 * tau_nom * e ** 2 * x / (1 + x ** 2), rtol=1e-12)
    assert w[0] > w_peak > w[-1]  # it braked through the peak


# ---- malformed -------------------------------------------------------------------------------
def test_heat_port_left_open_is_an_error_naming_it():
    m = clutch_into_capacitor(True)
    m2 = Model("open")
    m2.J1 = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m2.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m2.clutch = Clutch(mu_k=0.4, cgeo=0.1, use_heat_port=True)
    m2.fn = Constant(k=1.0)
    m2.connect(m2.J1.flange_b, m2.clutch.flange_a)
    m2.connect(m2.clutch.flange_b, m2.J2.flange_a)
    m2.connect(m2.fn.y, m2.clutch.f_normalized)
    with pytest.raises(ConnectorError, match=r"clutch\.heat_port.*must be connected.*connect "
                                             r"it.*use_heat_port=False"):
        gearlib.Simulator(m2)
    gearlib.Simulator(m)  # connected: fine


def test_heat_port_joined_to_a_flange_is_a_connector_error():
    m = Model("bad")
    m.J = Inertia(J=1.0)
    m.cap = HeatCapacitor(C=1.0)
    m.connect(m.J.flange_a, m.cap.port)
    with pytest.raises(ConnectorError, match=r"cannot connect FlangeConnector 'J\.flange_a' "
                                             r"\(rotational\) to HeatPortConnector 'cap\.port' "
                                             r"\(thermal\).*use_heat_port=True.*heat_port"):
        gearlib.Simulator(m)


def test_heat_port_joined_to_a_pin_or_a_signal_is_a_connector_error():
    m = Model("bad")
    m.R = Resistor(R=1.0)
    m.cap = HeatCapacitor(C=1.0)
    m.connect(m.R.p, m.cap.port)
    with pytest.raises(ConnectorError, match=r"\(electrical\) to HeatPortConnector.*\(thermal\)"
                                             r".*heat ports"):
        gearlib.Simulator(m)
    m = Model("bad2")
    m.s = TemperatureSensor()
    m.cap = HeatCapacitor(C=1.0)
    m.src = PrescribedTemperature()
    m.connect(m.s.T, m.cap.port)
    m.connect(m.s.T, m.src.T)
    with pytest.raises(ConnectorError, match=r"TemperatureSensor"):
        gearlib.Simulator(m)


@pytest.mark.parametrize("C", [0.0, -1.0])
def test_nonpositive_heat_capacity(C):
    m = Model("bad")
    m.cap = HeatCapacitor(C=C)
    m.amb = FixedTemperature(T=300.0)
    m.G = ThermalConductor(G=1.0)
    m.connect(m.cap.port, m.G.port_a)
    m.connect(m.G.port_b, m.amb.port)
    with pytest.raises(ParameterError, match=r"cap\.C.*HeatCapacitor 'cap'.*must be > 0"):
        gearlib.Simulator(m)


def test_negative_conductance_and_temperatures():
    def model(G=1.0, T=300.0, T0=350.0):
        m = Model("bad")
        m.cap = HeatCapacitor(C=1.0, T0=T0)
        m.amb = FixedTemperature(T=T)
        m.G = ThermalConductor(G=G)
        m.connect(m.cap.port, m.G.port_a)
        m.connect(m.G.port_b, m.amb.port)
        return m
    with pytest.raises(ParameterError, match=r"G\.G.*ThermalConductor 'G'.*must be >= 0"):
        gearlib.Simulator(model(G=-0.5))
    with pytest.raises(ParameterError, match=r"amb\.T.*\[K\] must be > 0"):
        gearlib.Simulator(model(T=-10.0))
    with pytest.raises(ParameterError, match=r"cap\.T0.*\[K\] must be > 0"):
        gearlib.Simulator(model(T0=0.0))


def test_conductors_alone_cannot_determine_their_temperatures():
    """A network of conductors (and a lossy element's heat port) without a capacitor or a
    temperature boundary: its temperatures are free up to a constant and the loss has nowhere
    to go; the flattener names the network."""
    m = Model("floating")
    m.a = ThermalConductor(G=1.0)
    m.b = ThermalConductor(G=2.0)
    m.connect(m.a.port_b, m.b.port_a)
    with pytest.raises(StructureError, match=r"thermal network of ThermalConductor 'a', "
                                             r"ThermalConductor 'b'.*neither a HeatCapacitor nor "
                                             r"a fixed temperature.*connect a HeatCapacitor"):
        gearlib.Simulator(m)
    m = m_damper(True)
    m.G = ThermalConductor(G=1.0)
    m.s = TemperatureSensor()
    m.connect(m.el.heat_port, m.G.port_a)
    m.connect(m.G.port_b, m.s.port)
    with pytest.raises(StructureError, match=r"thermal network of Damper 'el'.*heat ports "
                                             r"el\.heat_port"):
        gearlib.Simulator(m)


def test_a_heat_port_that_the_options_do_not_create():
    d = Damper(d=1.0)
    with pytest.raises(ConnectorError, match=r"no port 'heat_port'.*use_heat_port=True"):
        _ = d.heat_port
    with pytest.raises(gearlib.ModelError, match=r"no variable 'loss_power'.*use_heat_port=True"):
        _ = d.loss_power


def test_a_damper_with_a_heat_port_still_damps_in_the_linear_model():
    """``gearlib.linear.mechanical_matrices``: the damping matrix comes from the element's loss
    (``d w_rel^2``, Rayleigh), which with ``use_heat_port=True`` leaves as heat instead of being
    declared dissipated; the matrices are the same with and without the port."""
    from gearlib.components.rotational import Fixed
    from gearlib.linear import mechanical_matrices
    mats = []
    for hp in (False, True):
        m = Model("oscillator")
        m.f = Fixed()
        m.sd = SpringDamper(c=100.0, d=3.0, use_heat_port=hp)
        m.J = Inertia(J=2.0, phi0=0.0, w0=0.0)
        m.connect(m.f.flange, m.sd.flange_a)
        m.connect(m.sd.flange_b, m.J.flange_a)
        if hp:
            m.cap = HeatCapacitor(C=1.0)
            m.connect(m.sd.heat_port, m.cap.port)
        mm = mechanical_matrices(m, {}, ["J.phi"])
        mats.append((mm.M, mm.C, mm.K))
    for a, b in zip(*mats, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(mats[1][1], [[3.0]])

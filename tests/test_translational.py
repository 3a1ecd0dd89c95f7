"""Translational domain (gearlib.components.translational): closed forms, a vehicle on a road,
the rotational-translational converters, energy audits and malformed models.

Tolerances: IDAS with local relative tolerance ``RTOL = 1e-10``. A trajectory compared with its
closed form, or an energy balance (its integrals are states), keeps the global integration
error: a multiple of ``RTOL`` times the scale of the quantity that grows with the number of steps
and oscillations of the run. The bound is ``MARGIN RTOL = 1e-6`` of the scale (as in
test_balances.py and test_friction.py): well above that error, far below what a wrong sign, a
missing factor or a wrong energy declaration produces (a sizeable fraction of the scale).
Relations that the reduction makes exact (an alias such as ``s = radius phi``, the force of an
ideal converter) are algebraic in every sample: bound ``ALG = 1e-12`` of the scale (round-off of
a few operations).
"""
import math
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

import gearlib
from gearlib import Model
from gearlib.components.blocks import Constant
from gearlib.components.friction import Brake
from gearlib.components.rotational import ConstantTorque, Inertia, Spring as RotSpring
from gearlib.components.rotational import Torque
from gearlib.components.translational import (G_N, ConstantForce, Damper, Fixed, Force,
                                              ForceSensor, IdealGearR2T, IdealRollingWheel,
                                              Mass, PositionSensor, PowerSensor,
                                              QuadraticSpeedDependentForce, RoadLoad,
                                              SpeedSensor, Spring, SpringDamper)
from gearlib.errors import ConnectorError, GearlibError, ParameterError, StructureError
from energy import audit  # tests/energy.py

RTOL, ATOL = 1e-10, 1e-12
MARGIN = 1e4            # bound = MARGIN * RTOL * scale (see module docstring)
BOUND = MARGIN * RTOL
ALG = 1e-12             # algebraic relations, relative to their scale
DT = 1e-2               # s, output grid


def run(model, t_end, dt=DT, energy=True):
    sim = gearlib.Simulator(model, rtol=RTOL, atol=ATOL, energy=energy, dt=dt)
    res = sim.run(t_end)
    assert res.complete, res.message
    return sim, res


def close(actual, expected, scale, bound=BOUND):
    err = np.max(np.abs(np.asarray(actual) - np.asarray(expected)))
    assert err <= bound * scale, f"deviation {err:.3e} > {bound:.0e} * {scale:.4g}"
    return err


def check_energy(res):
    """``E_stored(t) - E_stored(0) = E_supplied(t) - E_dissipated(t)``, within ``BOUND`` of the
    throughput ``max|E| + max|S| + max D``; losses never decrease. Returns the residual."""
    residual, scale = audit(res)
    assert scale > 0
    err = residual / scale
    D = res["energy.dissipated"]
    assert err <= BOUND, f"energy residual {err:.3e} of the throughput {scale:.4g} J"
    assert np.all(np.diff(D) >= -BOUND * scale)
    return err


# ---- connectors ----------------------------------------------------------------------------
def test_translational_connector_is_exported_with_position_and_force():
    assert "TransFlange" in gearlib.__all__ and "TransSupport" in gearlib.__all__
    car = Mass(m=1.0)
    port = car.flange_a
    assert port.domain == "translational"
    assert [(n, u) for n, u, _ in port.potentials] == [("s", "m")]
    assert [(n, u) for n, u, _ in port.flows] == [("f", "N")]


def test_translational_flange_joined_to_a_rotational_one_is_a_connector_error():
    m = Model("m")
    m.wheel = Inertia(J=1.0)
    m.car = Mass(m=1000.0)
    m.connect(m.car.flange_a, m.wheel.flange_b)
    with pytest.raises(ConnectorError) as info:
        gearlib.Simulator(m)
    msg = str(info.value)
    assert "TransFlangeConnector 'car.flange_a' (translational)" in msg
    assert "FlangeConnector 'wheel.flange_b' (rotational)" in msg
    assert "IdealRollingWheel" in msg and "IdealGearR2T" in msg


# ---- closed forms --------------------------------------------------------------------------
def test_constant_force_on_a_mass():
    """``s = s0 + v0 t + F t^2 / (2 m)``, ``v = v0 + F t / m``, ``a = F / m``; the sensors read
    the same; the source supplies ``F (s - s0)`` = the kinetic energy gained."""
    F, M, s0, v0 = 30.0, 4.0, 0.5, -2.0
    m = Model("push")
    m.src = ConstantForce(f_constant=F)
    m.fs = ForceSensor()
    m.ps = PowerSensor()
    m.car = Mass(m=M, s0=s0, v0=v0)
    m.pos = PositionSensor()
    m.spd = SpeedSensor()
    m.connect(m.src.flange, m.fs.flange_a)
    m.connect(m.fs.flange_b, m.ps.flange_a)
    m.connect(m.ps.flange_b, m.car.flange_a)
    m.connect(m.car.flange_b, m.pos.flange)
    m.connect(m.car.flange_b, m.spd.flange)
    _, res = run(m, 3.0)
    t = res.time
    s = s0 + v0 * t + F * t ** 2 / (2 * M)
    v = v0 + F * t / M
    close(res["car.s"], s, np.max(np.abs(s)))
    close(res["car.v"], v, np.max(np.abs(v)))
    close(res["car.a"], F / M, F / M, ALG)
    close(res["pos.s"], res["car.s"], np.max(np.abs(s)), ALG)
    close(res["spd.v"], res["car.v"], np.max(np.abs(v)), ALG)
    close(res["fs.f"], F, F, ALG)               # the force passed from the source to the mass
    close(res["ps.power"], F * res["car.v"], F * np.max(np.abs(v)), ALG)
    close(res["energy.supplied"], F * (s - s0), F * np.max(np.abs(s - s0)))
    check_energy(res)


def oscillator(kind, M=2.0, c=200.0, d=3.0, s_fix=0.5, s_rel0=0.2, L=0.4, x0=0.1):
    """Fixed (at s_fix) -- spring-damper (unstretched s_rel0) -- Mass (length L), released at
    rest ``x0`` beyond its equilibrium ``s_eq = s_fix + s_rel0 + L/2``."""
    m = Model("osc")
    m.fix = Fixed(s0=s_fix)
    s_eq = s_fix + s_rel0 + L / 2
    m.car = Mass(m=M, L=L, s0=s_eq + x0, v0=0.0)
    if kind == "SpringDamper":
        m.sd = SpringDamper(c=c, d=d, s_rel0=s_rel0)
        m.connect(m.fix.flange, m.sd.flange_a)
        m.connect(m.sd.flange_b, m.car.flange_a)
    else:  # a Spring and a Damper in parallel
        m.sp = Spring(c=c, s_rel0=s_rel0)
        m.dp = Damper(d=d)
        for el in (m.sp, m.dp):
            m.connect(m.fix.flange, el.flange_a)
            m.connect(el.flange_b, m.car.flange_a)
    return m, s_eq


@pytest.mark.parametrize("kind", ["SpringDamper", "Spring+Damper"])
def test_mass_on_a_spring_damper_against_the_damped_oscillation(kind):
    """``x(t) = x0 exp(-zeta wn t) (cos(wd t) + zeta / sqrt(1 - zeta^2) sin(wd t))`` with ``wn =
    sqrt(c / m)``, ``zeta = d / (2 sqrt(c m))``, ``wd = wn sqrt(1 - zeta^2)``, about the
    equilibrium set by the fixed position, the unstretched length and the half length of the
    mass; the spring force at release is ``c x0`` (stretched: positive, pulling the mass
    back); the energy audit closes."""
    M, c, d, x0 = 2.0, 200.0, 3.0, 0.1
    m, s_eq = oscillator(kind, M=M, c=c, d=d, x0=x0)
    _, res = run(m, 4.0, dt=1e-3)
    wn = math.sqrt(c / M)
    zeta = d / (2 * math.sqrt(c * M))
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = res.time
    x = x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                        * np.sin(wd * t))
    close(res["car.s"] - s_eq, x, x0)
    assert np.ptp(res["car.s"]) > x0              # it really oscillates (both sides of s_eq)
    f_spring = res["sd.f"] if kind == "SpringDamper" else res["sp.f"]
    assert f_spring[0] == pytest.approx(c * x0, rel=ALG)          # stretched: f > 0
    assert res["car.flange_a.f"][0] == pytest.approx(-c * x0, rel=ALG)  # pulling the mass back
    close(res["car.flange_a.s"], res["car.s"] - 0.2, 1.0, ALG)   # L/2 = 0.2
    check_energy(res)
    assert res["energy.dissipated"][-1] > 0.9 * 0.5 * c * x0 ** 2   # most of it is gone


@pytest.mark.parametrize("force_direction", [False, True])
def test_quadratic_drag_coast_down(force_direction):
    """A mass coasting against ``f = f_nominal (v / v_nominal)^2`` (f_nominal < 0; at v > 0 both
    force_direction options brake): ``m dv/dt = -k v^2``, ``k = -f_nominal / v_nominal^2``,
    ``v(t) = v0 / (1 + k v0 t / m)``, ``s(t) = (m / k) ln(1 + k v0 t / m)``; the source's
    supplied power is the kinetic energy lost."""
    M, v0, f_nom, v_nom = 800.0, 30.0, -400.0, 20.0
    k = -f_nom / v_nom ** 2
    m = Model("coast")
    m.car = Mass(m=M, s0=0.0, v0=v0)
    m.drag = QuadraticSpeedDependentForce(f_nominal=f_nom, v_nominal=v_nom,
                                          force_direction=force_direction)
    m.connect(m.car.flange_b, m.drag.flange)
    _, res = run(m, 60.0)
    t = res.time
    v = v0 / (1 + k * v0 * t / M)
    s = M / k * np.log1p(k * v0 * t / M)
    close(res["car.v"], v, v0)
    close(res["car.s"], s, s[-1])
    assert res["car.v"][-1] < 0.5 * v0           # it has slowed down a lot
    close(res["drag.f"], -k * v ** 2, k * v0 ** 2)
    close(res["energy.supplied"], 0.5 * M * (v ** 2 - v0 ** 2), 0.5 * M * v0 ** 2)
    check_energy(res)


def test_force_between_two_masses_on_its_support():
    """A Force (use_support) between two free masses: ``a1 = F / m1``, ``a2 = -F / m2``, the
    momentum ``m1 v1 + m2 v2`` is constant and the source supplies ``F (v1 - v2)``."""
    F, m1, m2 = 12.0, 3.0, 5.0
    m = Model("pair")
    m.k = Constant(k=F)
    m.F = Force(use_support=True)
    m.A = Mass(m=m1, s0=1.0, v0=0.5)
    m.B = Mass(m=m2, s0=0.0, v0=2.0)
    m.connect(m.k.y, m.F.f)
    m.connect(m.F.flange, m.A.flange_a)
    m.connect(m.F.support, m.B.flange_b)
    _, res = run(m, 2.0)
    t = res.time
    close(res["A.v"], 0.5 + F / m1 * t, 0.5 + F / m1 * t[-1])
    close(res["B.v"], 2.0 - F / m2 * t, 2.0 + F / m2 * t[-1])
    p = m1 * res["A.v"] + m2 * res["B.v"]
    close(p, p[0], m1 * np.max(np.abs(res["A.v"])) + m2 * np.max(np.abs(res["B.v"])))
    check_energy(res)


# ---- a vehicle -----------------------------------------------------------------------------
CAR = dict(J=1.5, radius=0.31, M=1350.0, c_r=0.012, rho=1.2, c_d=0.29, area=2.2, T=420.0)


def vehicle(T=CAR["T"], grade=0.0, c_r=CAR["c_r"], rho=CAR["rho"], J=CAR["J"]):
    """Wheel inertia driven by a constant torque, IdealRollingWheel, vehicle Mass, RoadLoad."""
    m = Model("vehicle")
    m.T = ConstantTorque(tau_constant=T)
    m.wheel = Inertia(J=J, phi0=0.0, w0=0.0)
    m.tyre = IdealRollingWheel(radius=CAR["radius"])
    m.car = Mass(m=CAR["M"])
    m.road = RoadLoad(m_vehicle=CAR["M"], c_r=c_r, rho_air=rho, c_d=CAR["c_d"],
                      area=CAR["area"], grade=grade)
    m.connect(m.T.flange, m.wheel.flange_a)
    m.connect(m.wheel.flange_b, m.tyre.flangeR)
    m.connect(m.tyre.flangeT, m.car.flange_a)
    m.connect(m.car.flange_b, m.road.flange)
    return m


def road_load(v, grade=0.0, c_r=CAR["c_r"], rho=CAR["rho"], v_eps=0.01):
    W = CAR["M"] * G_N
    return (W * (c_r * math.cos(grade) * math.tanh(v / v_eps) + math.sin(grade))
            + 0.5 * rho * CAR["c_d"] * CAR["area"] * v * abs(v))


@pytest.fixture(scope="module")
def vehicle_run():
    sim, res = run(vehicle(), 600.0, dt=0.1)
    return sim, res


def test_vehicle_is_one_pair_of_states(vehicle_run):
    """The rolling wheel's rigid relation is eliminated: wheel and vehicle share one position
    and one speed state; ``car.s = radius wheel.phi`` to round-off."""
    sim, res = vehicle_run
    assert len(sim.modes.dae(()).state_vars) == 2
    r = CAR["radius"]
    close(res["car.s"], r * res["wheel.phi"], np.max(np.abs(res["car.s"])), ALG)
    close(res["car.v"], r * res["wheel.w"], np.max(np.abs(res["car.v"])), ALG)
    # the tyre force: 0 = radius flangeT.f + flangeR.tau
    tau = res["tyre.flangeR.tau"]
    close(r * res["tyre.flangeT.f"], -tau, np.max(np.abs(tau)), ALG)


def test_vehicle_reaches_the_speed_where_torque_over_radius_meets_the_road_load(vehicle_run):
    """``T / radius = m g c_r tanh(v / v_eps) + rho c_d A v^2 / 2`` (flat road), solved for v;
    after 600 s (about 18 time constants ``(m + J / r^2) / (rho c_d A v)`` of the approach) the
    speed has reached it."""
    _, res = vehicle_run
    v_ss = brentq(lambda v: CAR["T"] / CAR["radius"] - road_load(v), 1.0, 200.0, xtol=1e-14)
    close(res["car.v"][-1], v_ss, v_ss)
    assert abs(res["car.a"][-1]) <= BOUND * CAR["T"] / CAR["radius"] / CAR["M"]
    assert res["car.v"][len(res.time) // 20] < 0.9 * v_ss   # it was not there from the start


def test_vehicle_starts_with_the_equivalent_inertia(vehicle_run):
    """At v = 0 on the flat the road load is zero (tanh(0) = 0, no drag): the wheel accelerates
    at ``T / (J + m r^2)``, the vehicle at ``r`` times that."""
    _, res = vehicle_run
    r = CAR["radius"]
    alpha = CAR["T"] / (CAR["J"] + CAR["M"] * r ** 2)
    assert res["wheel.a"][0] == pytest.approx(alpha, rel=ALG)
    assert res["car.a"][0] == pytest.approx(r * alpha, rel=ALG)
    # not the bare vehicle mass: T / (r m) is 1.2 % larger here
    assert abs(CAR["T"] / (r * CAR["M"]) - r * alpha) > 1e3 * ALG * r * alpha


def test_vehicle_energy_audit(vehicle_run):
    """Work in = kinetic energy of wheel and vehicle + rolling and aerodynamic losses; the
    torque's work is ``T phi``, the stored energy ``J w^2 / 2 + m v^2 / 2``."""
    _, res = vehicle_run
    check_energy(res)
    S = res["energy.supplied"]
    close(S, CAR["T"] * res["wheel.phi"], np.max(np.abs(S)))
    kinetic = 0.5 * CAR["J"] * res["wheel.w"] ** 2 + 0.5 * CAR["M"] * res["car.v"] ** 2
    close(res["energy.stored"], kinetic, np.max(kinetic), ALG)
    assert res["energy.dissipated"][-1] > 0.5 * S[-1]   # most of the work went into the road


def test_vehicle_rolls_back_down_a_grade():
    """No torque, no rolling resistance, no drag, grade 4 deg, no wheel inertia: ``a = -g
    sin(grade)``; with the wheel inertia ``a = -m g sin(grade) / (m + J / r^2)``; the energy
    (kinetic + potential ``m g sin(grade) s``) is conserved."""
    grade = math.radians(4.0)
    for J in (1e-9, CAR["J"]):
        _, res = run(vehicle(T=0.0, grade=grade, c_r=0.0, rho=0.0, J=J), 5.0)
        M, r = CAR["M"], CAR["radius"]
        a = -M * G_N * math.sin(grade) / (M + J / r ** 2)
        t = res.time
        close(res["car.a"], a, abs(a), ALG)
        close(res["car.v"], a * t, abs(a) * t[-1])
        close(res["car.s"], a * t ** 2 / 2, abs(a) * t[-1] ** 2 / 2)
        # kinetic (wheel and vehicle) + potential: constant (zero here, it starts at s = v = 0),
        # within the bound of the kinetic energy gained
        kinetic = 0.5 * J * res["wheel.w"] ** 2 + 0.5 * M * res["car.v"] ** 2
        potential = M * G_N * math.sin(grade) * res["car.s"]
        close(res["energy.stored"], kinetic + potential, kinetic[-1], ALG)
        close(res["energy.stored"], res["energy.stored"][0], kinetic[-1])
        assert res["energy.supplied"][-1] == 0 and res["energy.dissipated"][-1] == 0
    assert a != pytest.approx(-G_N * math.sin(grade), rel=1e-4)   # the wheel inertia counts


def test_rolling_resistance_regularisation_creeps_on_a_gentle_grade():
    """With ``tan(grade) < c_r`` and no drive the regularised rolling resistance does not hold
    the vehicle: it creeps downhill at ``v = -v_eps atanh(tan(grade) / c_r)`` (RoadLoad's
    documented behaviour at standstill)."""
    grade, c_r, v_eps = math.atan(0.006), 0.012, 0.01
    m = Model("creep")
    m.car = Mass(m=CAR["M"], s0=0.0, v0=0.0)
    m.road = RoadLoad(m_vehicle=CAR["M"], c_r=c_r, rho_air=0.0, grade=grade, v_eps=v_eps)
    m.connect(m.car.flange_b, m.road.flange)
    _, res = run(m, 10.0)
    v_creep = -v_eps * math.atanh(math.tan(grade) / c_r)
    close(res["car.v"][-1], v_creep, abs(v_creep))
    check_energy(res)


# ---- IdealGearR2T --------------------------------------------------------------------------
@pytest.mark.parametrize("ratio", [25.0, -40.0])
def test_rack_and_pinion_kinematics_and_forces(ratio):
    """Inertia J driven by a constant torque T, IdealGearR2T (ratio rad/m) to a mass m on a
    spring: ``phi = ratio s`` (round-off), ``flangeT.f = -ratio flangeR.tau``; at rest the
    pinion accelerates at ``T / (J + m / ratio^2)``; one pair of states; the energy audit
    closes."""
    J, M, c, T = 2e-3, 5.0, 4e3, 3.0
    m = Model("rack")
    m.T = ConstantTorque(tau_constant=T)
    m.pinion = Inertia(J=J, phi0=0.0, w0=0.0)
    m.gear = IdealGearR2T(ratio=ratio)
    m.rack = Mass(m=M)
    m.spring = Spring(c=c)
    m.fix = Fixed()
    m.connect(m.T.flange, m.pinion.flange_a)
    m.connect(m.pinion.flange_b, m.gear.flangeR)
    m.connect(m.gear.flangeT, m.rack.flange_a)
    m.connect(m.rack.flange_b, m.spring.flange_a)
    m.connect(m.spring.flange_b, m.fix.flange)
    sim, res = run(m, 2.0, dt=1e-3)
    assert len(sim.modes.dae(()).state_vars) == 2
    close(res["pinion.phi"], ratio * res["rack.s"], np.max(np.abs(res["pinion.phi"])), ALG)
    tau = res["gear.flangeR.tau"]
    close(res["gear.flangeT.f"], -ratio * tau, abs(ratio) * np.max(np.abs(tau)), ALG)
    assert res["pinion.a"][0] == pytest.approx(T / (J + M / ratio ** 2), rel=ALG)
    # the undamped oscillation about the static deflection s = T ratio / c
    w = math.sqrt(c / (M + J * ratio ** 2))
    s_st = T * ratio / c
    close(res["rack.s"], s_st * (1 - np.cos(w * res.time)), abs(s_st))
    check_energy(res)


def test_rack_and_pinion_on_moving_supports_conserves_both_momenta():
    """Both supports free: the pinion's housing is an Inertia ``H``, the rack's guide a Mass
    ``C``; a torque source between pinion and housing. Nothing is grounded, so the angular
    momentum ``J_P w_P + J_H w_H`` and the linear momentum ``m_R v_R + m_C v_C`` are constant;
    ``phi_P - phi_H = ratio (s_R - s_C)`` to round-off; the energy audit closes."""
    ratio, T = 20.0, 2.0
    JP, JH, mR, mC = 1e-3, 0.02, 2.0, 6.0
    m = Model("floating_rack")
    m.k = Constant(k=T)
    m.T = Torque(use_support=True)
    m.P = Inertia(J=JP, phi0=0.0, w0=1.0)
    m.H = Inertia(J=JH, phi0=0.0, w0=-0.5)
    m.gear = IdealGearR2T(ratio=ratio, use_support_r=True, use_support_t=True)
    m.R = Mass(m=mR)
    m.C = Mass(m=mC, s0=0.0, v0=0.3)
    m.connect(m.k.y, m.T.tau)
    m.connect(m.T.flange, m.P.flange_a)
    m.connect(m.T.support, m.H.flange_a)
    m.connect(m.P.flange_b, m.gear.flangeR)
    m.connect(m.gear.supportR, m.H.flange_b)
    m.connect(m.gear.flangeT, m.R.flange_a)
    m.connect(m.gear.supportT, m.C.flange_a)
    _, res = run(m, 1.0, dt=1e-3)
    L = JP * res["P.w"] + JH * res["H.w"]
    close(L, L[0], JP * np.max(np.abs(res["P.w"])) + JH * np.max(np.abs(res["H.w"])))
    p = mR * res["R.v"] + mC * res["C.v"]
    close(p, p[0], mR * np.max(np.abs(res["R.v"])) + mC * np.max(np.abs(res["C.v"])))
    rel = res["P.phi"] - res["H.phi"]
    close(rel, ratio * (res["R.s"] - res["C.s"]), np.max(np.abs(rel)), ALG)
    assert np.ptp(res["C.v"]) > 0.1 * np.ptp(res["R.v"])     # the guide really moves
    check_energy(res)


# ---- the massless-node check across domains ------------------------------------------------
def braked_wheel(with_vehicle):
    """Motor inertia -- shaft spring -- Brake -- IdealRollingWheel [-- vehicle Mass]."""
    m = Model("braked_wheel")
    m.motor = Inertia(J=0.1, phi0=0.0, w0=10.0)
    m.shaft = RotSpring(c=1e3)
    m.brake = Brake(mu_k=0.3, mu_s=0.5, cgeo=0.1, fn_max=100.0)
    m.fn = Constant(k=1.0)
    m.tyre = IdealRollingWheel(radius=0.3)
    m.connect(m.motor.flange_b, m.shaft.flange_a)
    m.connect(m.shaft.flange_b, m.brake.flange_a)
    m.connect(m.brake.flange_b, m.tyre.flangeR)
    m.connect(m.fn.y, m.brake.f_normalized)
    if with_vehicle:
        m.car = Mass(m=1000.0)
        m.connect(m.tyre.flangeT, m.car.flange_a)
    return m


def test_vehicle_mass_behind_a_rolling_wheel_gives_the_brake_node_its_inertia():
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        gearlib.FlatSystem(braked_wheel(with_vehicle=True))
    with pytest.warns(UserWarning, match=r"Brake 'brake': the node at brake\.flange_a .*"
                                         r"tyre\.flangeT.*driven by Spring 'shaft'"):
        gearlib.FlatSystem(braked_wheel(with_vehicle=False))


# ---- malformed models ----------------------------------------------------------------------
@pytest.mark.parametrize("make, pattern", [
    (lambda: Mass(m=0.0), r"x\.m \(Mass 'x'\) = 0 \[kg\] must be > 0"),
    (lambda: Mass(m=-2.0), r"x\.m \(Mass 'x'\) = -2 \[kg\] must be > 0"),
    (lambda: RoadLoad(m_vehicle=1e3, c_r=-0.01), r"x\.c_r \(RoadLoad 'x'\) = -0\.01 .* >= 0"),
    (lambda: RoadLoad(m_vehicle=1e3, c_d=-0.3), r"x\.c_d \(RoadLoad 'x'\) = -0\.3 .* >= 0"),
    (lambda: RoadLoad(m_vehicle=1e3, rho_air=-1.2), r"x\.rho_air \(RoadLoad 'x'\) .* >= 0"),
    (lambda: RoadLoad(m_vehicle=1e3, area=-2.0), r"x\.area \(RoadLoad 'x'\) .* >= 0"),
    (lambda: RoadLoad(m_vehicle=-1e3), r"x\.m_vehicle \(RoadLoad 'x'\) .* > 0"),
    (lambda: RoadLoad(m_vehicle=1e3, v_eps=0.0), r"x\.v_eps \(RoadLoad 'x'\) .* > 0"),
    (lambda: RoadLoad(m_vehicle=1e3, grade=5.0), r"x\.grade \(RoadLoad 'x'\) = 5 \[rad\]: .*"
                                                  r"between -pi/2 and pi/2.*atan"),
    (lambda: Spring(c=-1.0), r"x\.c \(Spring 'x'\) .* > 0"),
    (lambda: Damper(d=-1.0), r"x\.d \(Damper 'x'\) .* >= 0"),
    (lambda: IdealRollingWheel(radius=0.0), r"x\.radius \(IdealRollingWheel 'x'\) .* > 0"),
    (lambda: IdealGearR2T(ratio=0.0), r"x\.ratio \(IdealGearR2T 'x'\) must not be zero"),
    (lambda: QuadraticSpeedDependentForce(f_nominal=-1.0, v_nominal=0.0),
     r"x\.v_nominal \(QuadraticSpeedDependentForce 'x'\) .* > 0"),
])
def test_bad_parameter_is_named(make, pattern):
    m = Model("m")
    m.x = make()
    m.anchor = Mass(m=1.0, s0=0.0, v0=0.0)
    first = next(p for p in m.x._ports.values() if p.domain == "translational")
    m.connect(first, m.anchor.flange_a)
    with pytest.raises(ParameterError, match=pattern):
        gearlib.Simulator(m)


def test_open_translational_support_asks_for_a_fixed():
    m = Model("m")
    m.F = ConstantForce(f_constant=1.0, use_support=True)
    m.car = Mass(m=1.0)
    m.connect(m.F.flange, m.car.flange_a)
    with pytest.raises(ConnectorError, match=r"TransSupportConnector 'F\.support' \(housing\) "
                       r"must be connected.*e\.g\. a Fixed.*ConstantForce 'F' with "
                       r"use_support=False"):
        gearlib.Simulator(m)
    m = Model("m")
    m.J = Inertia(J=1.0)
    m.tyre = IdealRollingWheel(radius=0.3, use_support_t=True)
    m.car = Mass(m=1.0)
    m.connect(m.J.flange_b, m.tyre.flangeR)
    m.connect(m.tyre.flangeT, m.car.flange_a)
    with pytest.raises(ConnectorError, match=r"'tyre\.supportT'.*must be connected.*Fixed.*"
                       r"use_support_t=False"):
        gearlib.Simulator(m)


@pytest.mark.parametrize("with_force", [False, True])
def test_translational_chain_without_mass_or_fixed_is_named(with_force):
    """A spring and a damper (or a force pushing a spring) with neither a Mass nor a Fixed:
    the positions have no reference, the reduction fails, and the error names the chain."""
    m = Model("m")
    m.s = Spring(c=10.0)
    if with_force:
        m.F = ConstantForce(f_constant=5.0)
        m.connect(m.F.flange, m.s.flange_a)
        names = r"Spring 's', ConstantForce 'F'"
    else:
        m.d = Damper(d=1.0)
        m.connect(m.s.flange_b, m.d.flange_a)
        names = r"Spring 's', Damper 'd'"
    with pytest.raises(StructureError, match=r"translational chain of " + names
                       + r" \(flanges .*\) has neither a Mass nor a Fixed.*Connect a Mass"):
        gearlib.Simulator(m)
    # anchored by a Fixed, the same elements form a valid model
    m.fix = Fixed()
    m.connect(m.fix.flange, m.s.flange_b if with_force else m.s.flange_a)
    m.car = Mass(m=1.0, s0=0.0, v0=0.0)
    m.connect(m.car.flange_a, m.s.flange_a if with_force else m.d.flange_b)
    try:
        gearlib.Simulator(m)
    except GearlibError as exc:  # pragma: no cover - the assertion message shows it
        pytest.fail(f"anchored chain rejected: {exc}")

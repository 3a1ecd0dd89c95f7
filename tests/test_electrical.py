"""Electrical components: RL circuit, DC motor steady states and step response against closed
forms, energy audit, the floating-circuit check and bad parameters."""
import math

import numpy as np
import pytest
import scipy.linalg

import gearlib
from gearlib import Model, Q
from gearlib.components.blocks import Step
from gearlib.components.electrical import (EMF, ConstantVoltage, CurrentSensor, DCMotor, Ground,
                                           Inductor, Resistor, SignalVoltage, VoltageSensor,
                                           VoltageSource)
from gearlib.components.rotational import ConstantTorque, Inertia
from gearlib.errors import ParameterError, StructureError


def rl_circuit(V=10.0, R=4.0, L=0.5):
    m = Model("rl")
    m.src = ConstantVoltage(V=V)
    m.R1 = Resistor(R=R)
    m.L1 = Inductor(L=L, i0=0.0)
    m.gnd = Ground()
    m.connect(m.src.p, m.R1.p)
    m.connect(m.R1.n, m.L1.p)
    m.connect(m.L1.n, m.src.n)
    m.connect(m.src.n, m.gnd.p)
    return m


def test_rl_step_response_time_constant():
    V, R, L = 10.0, 4.0, 0.5
    tau = L / R
    res = gearlib.simulate(rl_circuit(V, R, L), 8 * tau, rtol=1e-10, atol=1e-12)
    t = res.time
    np.testing.assert_allclose(res["R1.i"], V / R * (1 - np.exp(-t / tau)), rtol=0, atol=1e-8)
    np.testing.assert_allclose(res["L1.v"], V * np.exp(-t / tau), rtol=0, atol=1e-7)
    assert res.at("L1.i", tau) == pytest.approx(V / R * (1 - math.exp(-1)), abs=1e-8)
    # MSL signs: the source current i = p.i is negative when it delivers power
    np.testing.assert_allclose(res["src.i"], -res["R1.i"], atol=1e-12)


def test_signal_source_and_sensors():
    V, R, L, t0 = 6.0, 2.0, 0.1, 0.05
    m = Model("rl_sensed")
    m.step = Step(height=V, start_time=t0)
    m.src = VoltageSource()
    m.amp = CurrentSensor()
    m.R1 = Resistor(R=R)
    m.L1 = Inductor(L=L, i0=0.0)
    m.vm = VoltageSensor()
    m.gnd = Ground()
    m.connect(m.step.y, m.src.v_in)
    m.connect(m.src.p, m.amp.p)
    m.connect(m.amp.n, m.R1.p)
    m.connect(m.R1.n, m.L1.p)
    m.connect(m.L1.n, m.gnd.p)
    m.connect(m.src.n, m.gnd.p)
    m.connect(m.vm.p, m.L1.p)
    m.connect(m.vm.n, m.L1.n)
    res = gearlib.simulate(m, t0 + 0.5, rtol=1e-10, atol=1e-12)
    t = res.time
    s = np.clip(t - t0, 0, None)
    after = t > t0 + 1e-12
    i_exact = np.where(after, V / R * (1 - np.exp(-s * R / L)), 0.0)
    np.testing.assert_allclose(res["amp.i"], i_exact, atol=1e-8)
    np.testing.assert_allclose(res["amp.i"], res["L1.i"], atol=1e-12)
    np.testing.assert_allclose(res["vm.v"][after], V * np.exp(-s[after] * R / L), atol=1e-6)
    assert VoltageSource is SignalVoltage


# ---- DC motor -----------------------------------------------------------------------------
def motor_model(V, R, L, k_emf, J, T_load=0.0, k_t=None, w0=0.0, i0=0.0):
    m = Model("motor")
    m.src = ConstantVoltage(V=V)
    m.gnd = Ground()
    m.motor = DCMotor(R=R, L=L, k_emf=k_emf, k_t=k_t, J=J, w0=w0, i0=i0, phi0=0.0)
    m.load = ConstantTorque(tau_constant=-T_load)  # a constant torque opposing positive speed
    m.connect(m.src.p, m.motor.p)
    m.connect(m.motor.n, m.src.n)
    m.connect(m.src.n, m.gnd.p)
    m.connect(m.motor.flange, m.load.flange)
    return m


PAPER = dict(R=4.0, L=13.27e-3, k_emf=1.1745, J=Q(0.102, "oz.in.s2").to("kg.m2"))


def test_dc_motor_no_load_speed():
    V = 100.0
    res = gearlib.simulate(motor_model(V, **PAPER), 0.3, rtol=1e-10, atol=1e-12)
    assert res.final("motor.rotor.w") == pytest.approx(V / PAPER["k_emf"], rel=1e-8)
    assert abs(res.final("motor.inductor.i")) < 1e-7


@pytest.mark.parametrize("k_t", [None, 0.9])
def test_dc_motor_loaded_steady_state_from_torque_balance(k_t):
    V, T = 100.0, 2.0
    kt = PAPER["k_emf"] if k_t is None else k_t
    res = gearlib.simulate(motor_model(V, T_load=T, k_t=k_t, **PAPER), 0.3, rtol=1e-10,
                           atol=1e-12)
    I = T / kt
    assert res.final("motor.inductor.i") == pytest.approx(I, rel=1e-7)
    assert res.final("motor.rotor.w") == pytest.approx((V - PAPER["R"] * I) / PAPER["k_emf"],
                                                       rel=1e-8)
    # the source current flows into the motor at p (MSL signs) and the EMF torque is k_t i
    assert res.final("motor.p.i") == pytest.approx(I, rel=1e-7)
    assert res.final("motor.emf.tau") == pytest.approx(T, rel=1e-7)


def linear_response(A, b, x0, t):
    """x' = A x + b, x(0) = x0, at times t (augmented matrix exponential)."""
    n = len(x0)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = b
    return np.array([(scipy.linalg.expm(M * tk) @ np.append(x0, 1.0))[:n] for tk in t])


def test_dc_motor_step_response_matches_second_order_solution():
    # underdamped: s^2 + (R/L) s + k_e k_t/(L J) = s^2 + 20 s + 500
    V, R, L, ke, kt, J, T = 12.0, 1.0, 0.05, 0.5, 0.5, 0.01, 0.3
    res = gearlib.simulate(motor_model(V, R, L, ke, J, T_load=T, k_t=kt), 0.6, rtol=1e-10,
                           atol=1e-12)
    A = np.array([[-R / L, -ke / L], [kt / J, 0.0]])
    b = np.array([V / L, -T / J])
    x = linear_response(A, b, np.zeros(2), res.time)
    assert np.max(res["motor.inductor.i"]) > 1.2 * x[-1, 0]  # overshoot: it is 2nd order
    np.testing.assert_allclose(res["motor.inductor.i"], x[:, 0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(res["motor.rotor.w"], x[:, 1], rtol=0, atol=1e-7)


@pytest.mark.parametrize("k_t", [0.5, 0.35])
def test_motor_energy_balance_closes(k_t):
    V, R, L, ke, J, T = 12.0, 1.0, 0.05, 0.5, 0.01, 0.3
    res = gearlib.simulate(motor_model(V, R, L, ke, J, T_load=T, k_t=k_t), 0.5, rtol=1e-11,
                           atol=1e-13, energy=True)
    stored = res["energy.stored"]
    change = stored[-1] - stored[0]
    balance = res.final("energy.supplied") - res.final("energy.dissipated")
    assert change > 0.1
    assert change == pytest.approx(balance, rel=1e-7)
    # the EMF's declared imbalance (k_t - k_emf) i w is what makes it close when k_t != k_emf
    t = res.time
    imbalance = np.trapezoid((k_t - ke) * res["motor.emf.i"] * res["motor.emf.w"], t)
    if k_t != ke:
        assert abs(imbalance) > 1e3 * abs(change - balance)


def test_emf_support_reaction_conserves_angular_momentum():
    """A motor whose stator is a free inertia: the stator takes the reaction torque."""
    m = Model("free_stator")
    m.src = ConstantVoltage(V=10.0)
    m.gnd = Ground()
    m.R1 = Resistor(R=2.0)
    m.emf = EMF(k_emf=0.4, k_t=0.4, use_support=True)
    m.rotor = Inertia(J=0.02, w0=0.0, phi0=0.0)
    m.stator = Inertia(J=0.5, w0=0.0, phi0=0.0)
    m.connect(m.src.p, m.R1.p)
    m.connect(m.R1.n, m.emf.p)
    m.connect(m.emf.n, m.src.n)
    m.connect(m.src.n, m.gnd.p)
    m.connect(m.emf.flange, m.rotor.flange_a)
    m.connect(m.emf.support, m.stator.flange_a)
    res = gearlib.simulate(m, 1.0, rtol=1e-10, atol=1e-12)
    Lz = 0.02 * res["rotor.w"] + 0.5 * res["stator.w"]
    assert res.final("rotor.w") > 1.0
    np.testing.assert_allclose(Lz, 0.0, atol=1e-9)
    # relative speed: J_eff dw/dt = k (V - k w) / R with the reduced inertia of the pair
    J_eff = 0.02 * 0.5 / 0.52
    tau = 2.0 * J_eff / 0.4 ** 2
    np.testing.assert_allclose(res["emf.w"], 10.0 / 0.4 * (1 - np.exp(-res.time / tau)),
                               atol=1e-7)
    np.testing.assert_allclose(res["emf.support.tau"], -res["emf.flange.tau"], atol=1e-12)


# ---- structural check: reference potential ------------------------------------------------
def test_voltage_source_without_ground_names_the_circuit():
    m = Model("floating")
    m.src = ConstantVoltage(V=10.0)
    m.R1 = Resistor(R=4.0)
    m.connect(m.src.p, m.R1.p)
    m.connect(m.R1.n, m.src.n)
    with pytest.raises(StructureError, match=r"circuit of ConstantVoltage 'src', Resistor 'R1'.*"
                                             r"no reference potential.*Ground"):
        gearlib.FlatSystem(m)


def test_only_the_floating_circuit_is_named():
    m = rl_circuit()
    m.src2 = ConstantVoltage(V=1.0)
    m.R2 = Resistor(R=1.0)
    m.vm = VoltageSensor()  # measuring across does not ground the second circuit
    m.connect(m.src2.p, m.R2.p)
    m.connect(m.R2.n, m.src2.n)
    m.connect(m.vm.p, m.R2.p)
    m.connect(m.vm.n, m.gnd.p)
    with pytest.raises(StructureError) as exc:
        gearlib.FlatSystem(m)
    msg = str(exc.value)
    assert "ConstantVoltage 'src2'" in msg and "Resistor 'R2'" in msg
    assert "'R1'" not in msg and "'L1'" not in msg
    m.gnd2 = Ground()
    m.connect(m.gnd2.p, m.R2.n)
    res = gearlib.simulate(m, 0.1)
    np.testing.assert_allclose(res["vm.v"], 1.0, atol=1e-12)


def test_motor_without_ground_names_its_inner_components():
    m2 = Model("ungrounded")
    m2.src = ConstantVoltage(V=10.0)
    m2.motor = DCMotor(**PAPER)
    m2.connect(m2.src.p, m2.motor.p)
    m2.connect(m2.motor.n, m2.src.n)
    with pytest.raises(StructureError, match=r"Resistor 'motor\.resistor'.*Inductor "
                                             r"'motor\.inductor'.*EMF 'motor\.emf'"):
        gearlib.FlatSystem(m2)
    gearlib.FlatSystem(motor_model(10.0, **PAPER))  # the grounded one passes


# ---- bad input ----------------------------------------------------------------------------
def _flatten_single(comp):
    m = Model("bad")
    m.x = comp
    m.gnd = Ground()
    m.connect(m.x.p, m.gnd.p)
    m.connect(m.x.n, m.gnd.p)
    gearlib.Simulator(m)


@pytest.mark.parametrize("make, pattern", [
    (lambda: Resistor(R=0.0), r"x\.R .*must be > 0"),
    (lambda: Resistor(R=-4.0), r"x\.R .*must be > 0"),
    (lambda: Inductor(L=0.0), r"x\.L .*must be > 0"),
    (lambda: Inductor(L=-1e-3), r"x\.L .*must be > 0"),
    (lambda: EMF(k_emf=0.0), r"x\.k_emf .*must be > 0"),
    (lambda: EMF(k_emf=1.0, k_t=-1.0), r"x\.k_t .*must be > 0"),
])
def test_non_positive_element_values(make, pattern):
    with pytest.raises(ParameterError, match=pattern):
        _flatten_single(make())


@pytest.mark.parametrize("name", ["R", "L", "k_emf", "J"])
def test_non_positive_motor_values(name):
    values = dict(PAPER)
    values[name] = -1.0
    with pytest.raises(ParameterError, match=rf"motor\.{name} .*must be > 0"):
        gearlib.Simulator(motor_model(10.0, **values))


def test_units_mistake_in_a_quantity():
    with pytest.raises(ParameterError, match=r"Resistor.*R.*unit 'H'.*not compatible.*'Ohm'"):
        Resistor(R=Q(4, "H"))
    with pytest.raises(ParameterError, match=r"k_emf.*unit 'N.m'.*not compatible"):
        DCMotor(R=4.0, L=0.01, k_emf=Q(1.0, "N.m"), J=1e-3)
    assert Inductor(L=Q(13.27, "mH"))._params["L"].value == pytest.approx(0.01327)

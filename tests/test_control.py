"""Control blocks: algebraic blocks, integrator, derivative, limiter, and the PID speed
controller on a DC motor against the linear closed-loop solution; anti-windup."""
import math

import numpy as np
import pytest
import scipy.linalg

import gearlib
from gearlib import Model, Q
from gearlib.components.blocks import (PID, Add, Constant, Derivative, Feedback, Gain,
                                       Integrator, Limiter, Ramp, Sine, Step, TimeTable)
from gearlib.components.electrical import DCMotor, Ground, SignalVoltage
from gearlib.components.rotational import ConstantTorque, Inertia, SpeedSensor, Torque
from gearlib.errors import ParameterError, StructureError


def test_blocks_module_does_not_leak_time():
    import gearlib.components.blocks as blocks
    ns = {}
    exec("from gearlib.components.blocks import *", ns)
    assert "time" not in ns and "PID" in ns and "Constant" in ns
    assert set(blocks.__all__) <= set(ns)


def test_feedback_add_gain():
    m = Model("alg")
    m.a = Sine(amplitude=2.0, f=1.5)
    m.b = Ramp(height=3.0, duration=1.0)
    m.fb = Feedback()
    m.adder = Add(k1=0.5, k2=-2.0)
    m.g = Gain(k=4.0)
    m.connect(m.a.y, m.fb.u1)
    m.connect(m.b.y, m.fb.u2)
    m.connect(m.a.y, m.adder.u1)
    m.connect(m.b.y, m.adder.u2)
    m.connect(m.fb.y, m.g.u)
    res = gearlib.simulate(m, 1.0)
    t = res.time
    a, b = 2.0 * np.sin(2 * np.pi * 1.5 * t), 3.0 * t
    np.testing.assert_allclose(res["fb.y"], a - b, atol=1e-12)
    np.testing.assert_allclose(res["adder.y"], 0.5 * a - 2.0 * b, atol=1e-12)
    np.testing.assert_allclose(res["g.y"], 4.0 * (a - b), atol=1e-11)


def test_child_named_like_a_method_is_rejected():
    """(core fix) ``m.add = Add()`` used to replace the model's add() method."""
    m = Model("m")
    with pytest.raises(gearlib.ModelError, match=r"'add' would hide the Model attribute"):
        m.add = Add()


def test_integrator():
    m = Model("int")
    m.c = Ramp(height=2.0, duration=1.0)
    m.i = Integrator(k=3.0, y_start=-1.0)
    m.connect(m.c.y, m.i.u)
    res = gearlib.simulate(m, 1.0, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res["i.y"], -1.0 + 3.0 * res.time ** 2, atol=1e-8)


@pytest.mark.parametrize("offset, x_start", [(0.0, None), (5.0, 5.0)])
def test_filtered_derivative_of_a_ramp(offset, x_start):
    k, T, slope = 3.0, 0.1, 0.2
    m = Model("der")
    m.r = Ramp(height=slope * 10, duration=10.0, offset=offset)
    m.d = Derivative(k=k, T=T, x_start=x_start)
    m.connect(m.r.y, m.d.u)
    res = gearlib.simulate(m, 1.0, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res["d.y"], k * slope * (1 - np.exp(-res.time / T)), atol=1e-7)


def speed_of_accelerated_inertia(block):
    """An inertia (J = 2) under 4 N.m: its speed is a state with der = 2 rad/s^2."""
    m = Model("accel")
    m.J = Inertia(J=2.0, w0=1.0, phi0=0.0)
    m.tq = ConstantTorque(tau_constant=4.0)
    m.s = SpeedSensor()
    m.d = block
    m.connect(m.J.flange_a, m.tq.flange)
    m.connect(m.J.flange_b, m.s.flange)
    m.connect(m.s.w, m.d.u)
    return m


def test_ideal_derivative_of_a_state():
    res = gearlib.simulate(speed_of_accelerated_inertia(Derivative(k=3.0, T=0.0)), 1.0)
    np.testing.assert_allclose(res["d.y"], 3.0 * 2.0, rtol=1e-12)


def test_ideal_derivative_of_a_non_state_is_a_structural_error():
    m = Model("der")
    m.r = Ramp(height=1.0, duration=1.0)
    m.d = Derivative(T=0.0)
    m.connect(m.r.y, m.d.u)
    with pytest.raises(StructureError, match=r"d\.x"):
        gearlib.simulate(m, 1.0)


def test_derivative_structure_cannot_be_switched_by_override():
    sim = gearlib.Simulator(speed_of_accelerated_inertia(Derivative(k=3.0, T=0.0)))
    with pytest.raises(ParameterError, match=r"d\.T.*built with T = 0"):
        sim.run(0.1, params={"d.T": 0.01})
    with pytest.raises(ParameterError, match=r"Derivative 'd'.*x_start.*ideal derivative"):
        gearlib.FlatSystem(speed_of_accelerated_inertia(Derivative(T=0.0, x_start=1.0)))


def test_limiter():
    m = Model("lim")
    m.s = Sine(amplitude=2.0, f=2.0)
    m.l1 = Limiter(u_max=0.8, u_min=-0.5)
    m.l2 = Limiter(u_max=1.5)
    m.connect(m.s.y, m.l1.u)
    m.connect(m.s.y, m.l2.u)
    res = gearlib.simulate(m, 1.0)
    u = 2.0 * np.sin(4 * np.pi * res.time)
    np.testing.assert_allclose(res["l1.y"], np.clip(u, -0.5, 0.8), atol=1e-12)
    np.testing.assert_allclose(res["l2.y"], np.clip(u, -1.5, 1.5), atol=1e-12)


def test_limiter_min_above_max():
    m = Model("m")
    m.c = Constant(k=0.0)
    m.lim = Limiter(u_max=1.0, u_min=2.0)
    m.connect(m.c.y, m.lim.u)
    with pytest.raises(ParameterError, match=r"Limiter 'lim'.*u_min = 2 .*greater than u_max = 1"):
        gearlib.FlatSystem(m)


# ---- PID on the paper's motor -------------------------------------------------------------
KE, R, L = 1.1745, 4.0, 13.27e-3
J = Q(0.102, "oz.in.s2").to("kg.m2")
W_SET = Q(800, "rpm").to("rad/s")
GAINS = dict(kp=Q(0.01, "V/rpm"), kI=Q(0.1, "V/rpm/s"), kd=Q(0.001, "V.s/rpm"))


def test_paper_gains_in_si():
    pid = PID(**GAINS)
    v = {k: pid._params[k].value for k in ("kp", "kI", "kd")}
    assert v["kp"] == pytest.approx(0.01 * 60 / (2 * math.pi), rel=1e-12)
    assert v["kI"] == pytest.approx(0.1 * 60 / (2 * math.pi), rel=1e-12)
    assert v["kd"] == pytest.approx(0.001 * 60 / (2 * math.pi), rel=1e-12)
    with pytest.raises(ParameterError, match=r"kp.*unit 'V' .*not compatible.*V\.s/rad"):
        PID(kp=Q(0.01, "V"))


def speed_loop(pid, load, setpoint=None):
    """The paper's motor, starting at 800 rpm without current, under PID speed control;
    ``load`` is the signal block driving a Torque source (N.m)."""
    m = Model("speed_loop")
    m.setpoint = Constant(k=W_SET) if setpoint is None else setpoint
    m.pid = pid
    m.amp = SignalVoltage()
    m.gnd = Ground()
    m.motor = DCMotor(R=R, L=L, k_emf=KE, J=J, w0=W_SET, i0=0.0, phi0=0.0)
    m.speed = SpeedSensor()
    m.load = Torque()
    m.profile = load
    m.connect(m.setpoint.y, m.pid.u_s)
    m.connect(m.speed.w, m.pid.u_m)
    m.connect(m.pid.y, m.amp.v_in)
    m.connect(m.amp.p, m.motor.p)
    m.connect(m.motor.n, m.amp.n)
    m.connect(m.amp.n, m.gnd.p)
    m.connect(m.motor.flange, m.speed.flange)
    m.connect(m.motor.flange, m.load.flange)
    m.connect(m.profile.y, m.load.tau)
    return m


def closed_loop_reference(t, kp, kI, kd, Tf, T_load, t_step):
    """Linear closed loop [i, w, I, D] (ideal or filtered derivative on measurement) with a
    load torque step at t_step, solved with matrix exponentials."""
    # dw/dt = (KE i - T)/J;  D = -kd dw/dt (Tf = 0) or Tf dD/dt = -kd dw/dt - D
    def system(T):
        A = np.zeros((4, 4))
        b = np.zeros(4)
        A[1, 0], b[1] = KE / J, -T / J
        A[2, 1], b[2] = -kI, kI * W_SET
        # V = kp (W_SET - w) + I + D
        if Tf == 0:
            Vi, Vw, VI, Vc = -kd * KE / J, -kp, 1.0, kp * W_SET + kd * T / J
            VD = 0.0
        else:
            Vi, Vw, VI, VD, Vc = 0.0, -kp, 1.0, 1.0, kp * W_SET
            A[3, 0], A[3, 3], b[3] = -kd * KE / (J * Tf), -1.0 / Tf, kd * T / (J * Tf)
        A[0, :] = np.array([Vi - R, Vw - KE, VI, VD]) / L
        b[0] = Vc / L
        return A, b

    def propagate(x0, A, b, dt):
        M = np.zeros((5, 5))
        M[:4, :4], M[:4, 4] = A, b
        return (scipy.linalg.expm(M * dt) @ np.append(x0, 1.0))[:4]

    x0 = np.array([0.0, W_SET, KE * W_SET, 0.0])
    A0, b0 = system(0.0)
    A1, b1 = system(T_load)
    x_step = propagate(x0, A0, b0, t_step)
    out = []
    for tk in t:
        out.append(propagate(x0, A0, b0, tk) if tk < t_step else
                   propagate(x_step, A1, b1, tk - t_step))
    return np.array(out)


@pytest.mark.parametrize("Tf", [0.0, 0.004])
def test_pid_holds_speed_under_load_step(Tf):
    T_load, t_step, t_end = 2.0, 0.5, 25.0
    pid = PID(**GAINS, Tf=Tf, I_start=KE * W_SET)
    res = gearlib.simulate(speed_loop(pid, Step(height=-T_load, start_time=t_step)), t_end,
                           rtol=1e-10, atol=1e-12)
    kp, kI, kd = (pid._params[k].value for k in ("kp", "kI", "kd"))
    t = res.time
    # a steady start: nothing moves before the load step
    before = t < t_step
    np.testing.assert_allclose(res["motor.rotor.w"][before], W_SET, rtol=1e-10)
    # the whole transient against the linear closed loop
    sel = slice(None, None, 25)
    ref = closed_loop_reference(t[sel], kp, kI, kd, Tf, T_load, t_step)
    np.testing.assert_allclose(res["motor.rotor.w"][sel], ref[:, 1], atol=1e-6)
    np.testing.assert_allclose(res["motor.inductor.i"][sel], ref[:, 0], atol=1e-6)
    np.testing.assert_allclose(res["pid.I"][sel], ref[:, 2], atol=1e-6)
    # the speed sags by a few rad/s, then integral action removes the error completely
    assert res["pid.e"].max() > 2.0
    assert abs(res.final("pid.e")) < 1e-6
    assert res.final("pid.I") == pytest.approx(KE * W_SET + R * T_load / KE, rel=1e-9)
    assert res.final("motor.inductor.i") == pytest.approx(T_load / KE, rel=1e-8)


def test_without_integral_action_the_error_stays():
    """The same loop as a P(D) controller keeps the closed-form offset R T / (k_t (k_emf + kp))."""
    T_load = 2.0
    pid = PID(kp=GAINS["kp"], kd=GAINS["kd"], I_start=KE * W_SET)
    res = gearlib.simulate(speed_loop(pid, Step(height=-T_load, start_time=0.5)), 2.0)
    kp = pid._params["kp"].value
    assert res.final("pid.e") == pytest.approx(R * T_load / (KE * (KE + kp)), rel=1e-6)


def test_derivative_on_measurement_has_no_setpoint_kick():
    step = 10.0
    pid = PID(**GAINS, I_start=KE * W_SET)
    setpoint = Step(height=step, offset=W_SET, start_time=0.5)
    res = gearlib.simulate(speed_loop(pid, Constant(k=0.0), setpoint), 0.6)
    kp = pid._params["kp"].value
    k = int(np.searchsorted(res.time, 0.5, side="left"))  # the step: samples before, after
    assert res.time[k] == res.time[k + 1] == 0.5
    assert res["pid.D"][k] == pytest.approx(0.0, abs=1e-12)
    assert res["pid.D"][k + 1] == pytest.approx(0.0, abs=1e-12)  # no derivative kick
    assert res["pid.y"][k + 1] - res["pid.y"][k] == pytest.approx(kp * step, rel=1e-9)


def test_derivative_on_error_equals_measurement_for_a_constant_setpoint():
    load = Step(height=-2.0, start_time=0.2)
    r1 = gearlib.simulate(speed_loop(PID(**GAINS, I_start=KE * W_SET), load), 1.0)
    pid2 = PID(**GAINS, I_start=KE * W_SET, derivative_on="error")
    r2 = gearlib.simulate(speed_loop(pid2, Step(height=-2.0, start_time=0.2)), 1.0)
    assert np.max(np.abs(r1["pid.D"])) > 0.1
    np.testing.assert_allclose(r1["pid.D"], r2["pid.D"], atol=1e-6)


def saturation_run(anti_windup, t_on=0.5, t_off=5.5, T_load=5.0, u_max=105.0, t_end=20.0):
    pid = PID(**GAINS, I_start=KE * W_SET, u_max=u_max, anti_windup=anti_windup)
    load = TimeTable(times=[t_on, t_on + 0.01, t_off, t_off + 0.01],
                     values=[0.0, -T_load, -T_load, 0.0])
    res = gearlib.simulate(speed_loop(pid, load), t_end)
    return pid, res


def recovery_time(res, t_off, band=0.5):
    """Time after t_off of the last sample with |e| > band (rad/s)."""
    t, e = res.time, res["pid.e"]
    late = (t > t_off) & (np.abs(e) > band)
    assert late.any() and t[late].max() < t[-1] - 1.0, "not recovered within the run"
    return t[late].max() - t_off


def test_anti_windup_bounds_the_integrator_and_speeds_recovery():
    t_off, u_max = 5.5, 105.0
    # holding 5 N.m at 800 rpm needs k_emf w + R T / k_t = 115.4 V > u_max: the output saturates
    assert KE * W_SET + R * 5.0 / KE > u_max + 10
    pid, aw = saturation_run(True)
    _, free = saturation_run(False)
    for res in (aw, free):
        np.testing.assert_array_less(res["pid.y"], u_max + 1e-9)
        assert np.mean(res["pid.y"][(res.time > 1.0) & (res.time < t_off)] == u_max) > 0.9
    kI = pid._params["kI"].value
    Tt = math.sqrt(pid._params["kd"].value / kI)  # documented default sqrt(Ti Td)
    assert Tt == pytest.approx(0.1, rel=1e-12)
    # back-calculation: the integral term settles where kI e = (y_unsat - u_max) / Tt
    bound = u_max + kI * Tt * aw["pid.e"].max()
    assert aw["pid.I"].max() < bound
    # without anti-windup the integral term is I_start + kI * integral(e) and runs far away
    on = free.time <= t_off
    wound = KE * W_SET + kI * np.trapezoid(free["pid.e"][on], free.time[on])
    assert free.at("pid.I", t_off) == pytest.approx(wound, rel=1e-4)
    assert free["pid.I"].max() > bound + 20.0
    # after the load is removed, the wound-up controller overshoots more and recovers later
    assert aw["pid.e"][aw.time > t_off].min() > 1.5 * free["pid.e"][free.time > t_off].min()
    assert recovery_time(aw, t_off) < 0.5 * recovery_time(free, t_off)


# ---- bad input ----------------------------------------------------------------------------
def test_pid_limits_min_above_max():
    m = speed_loop(PID(kp=1.0, u_max=24.0, u_min=30.0), Constant(k=0.0))
    with pytest.raises(ParameterError, match=r"PID 'pid'.*u_min = 30 is greater than u_max = 24"):
        gearlib.FlatSystem(m)


def test_pid_structure_is_fixed_at_construction():
    sim = gearlib.Simulator(speed_loop(PID(kp=GAINS["kp"], kI=GAINS["kI"], I_start=KE * W_SET),
                                       Constant(k=0.0)))
    with pytest.raises(ParameterError, match=r"pid\.kd.*without derivative term"):
        sim.run(0.1, params={"pid.kd": 0.01})
    res = sim.run(0.1, params={"pid.kp": 0.2})  # other gains can be changed freely
    assert res.parameters["pid.kp"] == 0.2
    with pytest.raises(ParameterError, match=r"PID 'pid'.*pure integral controller.*Tt"):
        gearlib.FlatSystem(speed_loop(PID(kp=0.0, kI=1.0, u_max=10.0), Constant(k=0.0)))

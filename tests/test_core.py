"""Framework core: closed-form mechanics, gears through the alias pass, structural errors."""
import math
from itertools import pairwise

import numpy as np
import pytest
import scipy.linalg

import gearlib
from gearlib import Component, Model, Parameter, Variable, der
from gearlib.components.blocks import Constant, Step
from gearlib.components.rotational import (ConstantTorque, Damper, Fixed, IdealGear, Inertia,
                                           Spring, SpringDamper, Torque)
from gearlib.errors import (ConnectorError, ModelError, ParameterError, SimulationError,
                            StructureError)


def test_inertia_under_constant_torque():
    m = Model("free_body")
    m.J1 = Inertia(J=2.0, phi0=0.5, w0=1.0)
    m.src = ConstantTorque(tau_constant=4.0)
    m.connect(m.src.flange, m.J1.flange_a)
    res = gearlib.simulate(m, 1.5, rtol=1e-12, atol=1e-14)
    t = res.time
    np.testing.assert_allclose(res["J1.w"], 1.0 + 2.0 * t, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(res["J1.phi"], 0.5 + t + t ** 2, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(res["J1.a"], 2.0, rtol=1e-12)


def oscillator(c=100.0, J=1.0, d=None, phi0=1.0):
    m = Model("oscillator")
    m.fix = Fixed()
    m.s = Spring(c=c) if d is None else SpringDamper(c=c, d=d)
    m.J = Inertia(J=J, phi0=phi0, w0=0.0)
    m.connect(m.fix.flange, m.s.flange_a)
    m.connect(m.s.flange_b, m.J.flange_a)
    return m


def test_undamped_oscillator_frequency_and_energy_over_100_periods():
    c, J = 100.0, 1.0
    w = math.sqrt(c / J)
    T = 2 * math.pi / w
    # BDF is not symplectic: conserving energy to 1e-8 over 100 periods needs a tight tolerance
    res = gearlib.simulate(oscillator(c, J), 100 * T, rtol=1e-14, atol=1e-16, dt=T / 60, energy=True)
    E = res["energy.stored"]
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8
    phi = res["J.phi"]
    # frequency from the downward zero crossings (linear interpolation)
    k = np.nonzero((phi[:-1] > 0) & (phi[1:] <= 0))[0]
    tz = res.time[k] - phi[k] * (res.time[k + 1] - res.time[k]) / (phi[k + 1] - phi[k])
    period = np.mean(np.diff(tz))
    assert len(tz) >= 99
    assert abs(period - T) / T < 1e-6


def test_damped_oscillator_against_analytic_decay():
    c, J, d = 100.0, 1.0, 1.2
    res = gearlib.simulate(oscillator(c, J, d), 5.0, rtol=1e-11, atol=1e-13)
    zeta = d / (2 * math.sqrt(c * J))
    wn = math.sqrt(c / J)
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = res.time
    exact = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    np.testing.assert_allclose(res["J.phi"], exact, atol=1e-8)
    assert res["s.tau"][0] == pytest.approx(c * 1.0)  # stretched spring: positive torque
    assert res["J.flange_a.tau"][0] == pytest.approx(-c * 1.0)  # pulling the inertia back


def test_gear_is_one_state_with_reflected_inertia():
    Ja, Jb, ratio, T = 0.3, 2.0, -3.5, 1.7
    m = Model("geared")
    m.src = ConstantTorque(tau_constant=T)
    m.A = Inertia(J=Ja, phi0=0.0, w0=2.0)
    m.gear = IdealGear(ratio=ratio)
    m.B = Inertia(J=Jb)
    m.connect(m.src.flange, m.A.flange_a)
    m.connect(m.A.flange_b, m.gear.flange_a)
    m.connect(m.gear.flange_b, m.B.flange_a)
    sim = gearlib.Simulator(m, rtol=1e-12, atol=1e-14)
    dae = sim.modes.dae(())
    assert [v.full_name for v in dae.state_vars] == ["A.phi", "A.w"]
    res = sim.run(1.0)
    # kinematic ratio holds to rounding (an alias, not an integrated constraint)
    np.testing.assert_allclose(res["A.w"], ratio * res["B.w"], rtol=4e-16, atol=0)
    np.testing.assert_allclose(res["A.phi"], ratio * res["B.phi"], rtol=4e-16, atol=1e-300)
    a = T / (Ja + Jb / ratio ** 2)  # torque over reflected inertia at the A side
    np.testing.assert_allclose(res["A.a"], a, rtol=1e-12)
    np.testing.assert_allclose(res["A.w"], 2.0 + a * res.time, rtol=1e-10)
    # gear torques: B sees ratio times the torque at A
    np.testing.assert_allclose(res["gear.flange_b.tau"], -ratio * res["gear.flange_a.tau"], rtol=1e-12)


def two_stage_model(r1=4.0, r2=3.0, Jm=2e-3, Ji=5e-3, JL=0.5, c1=5e3, d1=0.5, c2=2e4, d2=2.0,
                    dL=0.2, T=1.0, t_step=0.1):
    m = Model("two_stage")
    m.drive = Step(height=T, start_time=t_step)
    m.torque = Torque()
    m.motor = Inertia(J=Jm, phi0=0.0, w0=0.0)
    m.gear1 = IdealGear(ratio=r1)
    m.shaft1 = SpringDamper(c=c1, d=d1)
    m.middle = Inertia(J=Ji, phi0=0.0, w0=0.0)
    m.gear2 = IdealGear(ratio=r2)
    m.shaft2 = SpringDamper(c=c2, d=d2)
    m.load = Inertia(J=JL, phi0=0.0, w0=0.0)
    m.drag = Damper(d=dL)
    m.ground = Fixed()
    m.connect(m.drive.y, m.torque.tau)
    chain = [m.torque, m.motor, m.gear1, m.shaft1, m.middle, m.gear2, m.shaft2, m.load, m.drag]
    m.connect(m.torque.flange, m.motor.flange_a)
    for a, b in pairwise(chain[1:]):
        m.connect(a.flange_b, b.flange_a)
    m.connect(m.drag.flange_b, m.ground.flange)
    return m


def test_two_gear_chain_with_shafts_against_hand_derived_linear_ode():
    p = dict(r1=4.0, r2=3.0, Jm=2e-3, Ji=5e-3, JL=0.5, c1=5e3, d1=0.5, c2=2e4, d2=2.0, dL=0.2)
    res = gearlib.simulate(two_stage_model(**p), 1.0, rtol=1e-11, atol=1e-13)
    # Lagrange, coordinates q = [phi_motor, phi_middle, phi_load]:
    # V = c1/2 (phi_i - phi_m/r1)^2 + c2/2 (phi_L - phi_i/r2)^2, same form for the dampers
    r1, r2 = p["r1"], p["r2"]
    a1 = np.array([-1 / r1, 1.0, 0.0])
    a2 = np.array([0.0, -1 / r2, 1.0])
    K = p["c1"] * np.outer(a1, a1) + p["c2"] * np.outer(a2, a2)
    C = p["d1"] * np.outer(a1, a1) + p["d2"] * np.outer(a2, a2) + np.diag([0, 0, p["dL"]])
    M = np.diag([p["Jm"], p["Ji"], p["JL"]])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ K, -Mi @ C]])
    B = np.concatenate([np.zeros(3), Mi @ np.array([1.0, 0, 0])])
    aug = np.zeros((7, 7))
    aug[:6, :6] = A
    aug[:6, 6] = B
    for t in (0.05, 0.1, 0.13, 0.37, 0.62, 1.0):
        k = int(np.argmin(np.abs(res.time - t)))  # a sample instant (no interpolation error)
        s = max(res.time[k] - 0.1, 0.0)
        x = scipy.linalg.expm(aug * s)[:6, 6]  # response to a unit step at 0.1 s
        assert res["motor.w"][k] == pytest.approx(x[3], rel=1e-8, abs=1e-10)
        assert res["middle.w"][k] == pytest.approx(x[4], rel=1e-8, abs=1e-10)
        assert res["load.w"][k] == pytest.approx(x[5], rel=1e-8, abs=1e-10)
        # a difference of angles of ~10 rad: absolute accuracy
        assert res["shaft2.phi_rel"][k] == pytest.approx(a2 @ x[:3], abs=1e-9)


# ---- bad input ----------------------------------------------------------------------------------
def test_nearly_coincident_time_events_are_one_breakpoint():
    """A Ramp from 0.2 s over 0.4 s ends at 0.2 + 0.4 = 0.6000000000000001 s, a TimeTable has a
    knot at 0.6 s: one breakpoint, not a segment of 1.1e-16 s (whose samples were ~200
    duplicates). The drive J w' = ramp + table then gives w(1 s) = (0.2 + 0.4) + 0.5 = 1.1 rad/s
    (the ramp's area and the table's triangle), and only the breakpoints repeat a sample time
    (their values before and after)."""
    from gearlib.components.blocks import Add, Ramp, TimeTable
    from gearlib.components.rotational import Torque

    m = Model("coincident")
    m.J = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.drive = Torque()
    m.r = Ramp(height=1.0, duration=0.4, start_time=0.2)
    m.tt = TimeTable(times=[0.0, 0.6, 1.0], values=[0.0, 1.0, 0.0])
    m.sum = Add()
    m.connect(m.r.y, m.sum.u1)
    m.connect(m.tt.y, m.sum.u2)
    m.connect(m.sum.y, m.drive.tau)
    m.connect(m.drive.flange, m.J.flange_a)
    res = gearlib.Simulator(m, rtol=1e-10, atol=1e-12).run(1.0, tape=True)
    assert 0.2 + 0.4 != 0.6
    assert [(s.t0, s.t1) for s in res.tape.segments] == [(0.0, 0.2), (0.2, 0.6), (0.6, 1.0)]
    repeated = res.time[1:][np.diff(res.time) == 0]
    assert sorted(repeated) == [0.2, 0.6]
    assert res.final("J.w") == pytest.approx(1.1, rel=1e-8)


def test_unconnected_signal_input_is_named():
    m = Model("m")
    m.J = Inertia(J=1.0)
    m.torque = Torque()
    m.connect(m.torque.flange, m.J.flange_a)
    with pytest.raises(ConnectorError, match=r"torque\.tau.*not connected"):
        gearlib.Simulator(m)


def test_incompatible_ports():
    m = Model("m")
    m.J = Inertia(J=1.0)
    m.k = Constant(k=1.0)
    with pytest.raises(ConnectorError, match=r"cannot connect .*J\.flange_a.*rotational.*k\.y.*signal"):
        m.connect(m.J.flange_a, m.k.y)
        gearlib.Simulator(m)


def test_duplicate_component_name():
    m = Model("m")
    m.add("J1", Inertia(J=1.0))
    with pytest.raises(ModelError, match="duplicate name 'J1'"):
        m.add("J1", Inertia(J=2.0))
    with pytest.raises(ModelError, match="duplicate name 'J1'"):
        m.J1 = Inertia(J=2.0)


def test_two_sources_fixing_the_same_angle_is_over_determined():
    m = Model("m")
    m.fix1 = Fixed()
    m.fix2 = Fixed(phi0=0.1)
    m.J = Inertia(J=1.0)
    m.connect(m.fix1.flange, m.J.flange_a)
    m.connect(m.fix2.flange, m.J.flange_b)
    with pytest.raises(StructureError, match=r"over-determined.*fixed by Fixed .fix1. and Fixed .fix2."):
        gearlib.Simulator(m).run(1.0)


class _Loose(Component):
    """A variable without an equation."""
    x = Variable("1", "undetermined")


def test_under_determined_names_the_variable():
    m = Model("m")
    m.J = Inertia(J=1.0, w0=0.0)
    m.loose = _Loose()
    with pytest.raises(StructureError, match=r"Under-determined.*loose\.x"):
        gearlib.Simulator(m).run(1.0)


class _HighIndex(Component):
    """Two states tied by a nonlinear constraint (index 2)."""
    x = Variable("1", state=2)
    y = Variable("1", state=2)

    def equations(self):
        return [der(self.x) == 1.0, der(self.y) == self.y, self.x ** 2 == self.y]


def test_high_index_constraint_is_reported():
    m = Model("m")
    m.h = _HighIndex()
    with pytest.raises(StructureError, match=r"constrains the states .*h\.x"):
        gearlib.Simulator(m).run(1.0)


@pytest.mark.parametrize("J, msg", [(-1.0, "must be > 0"), (0.0, "must be > 0"),
                                    (float("nan"), "not finite"), (float("inf"), "not finite")])
def test_bad_inertia_values(J, msg):
    m = Model("m")
    m.J1 = Inertia(J=J)
    with pytest.raises(ParameterError, match=rf"J1\.J.*Inertia 'J1'.*{msg}"):
        gearlib.Simulator(m)


def test_zero_gear_ratio():
    m = Model("m")
    m.A = Inertia(J=1.0)
    m.g = IdealGear(ratio=0.0)
    m.B = Inertia(J=1.0)
    m.connect(m.A.flange_b, m.g.flange_a)
    m.connect(m.g.flange_b, m.B.flange_a)
    with pytest.raises(ParameterError, match=r"g\.ratio.*must not be zero"):
        gearlib.Simulator(m)


def test_unknown_parameter_and_component_parameter():
    with pytest.raises(ParameterError, match=r"unknown parameter.*'JJ'.*Inertia has \['J'"):
        Inertia(JJ=1.0)
    m = oscillator()
    sim = gearlib.Simulator(m)
    with pytest.raises(ParameterError, match=r"unknown parameter 's\.cc'; did you mean s\.c"):
        sim.run(1.0, params={"s.cc": 3.0})
    with pytest.raises(ParameterError, match=r"s\.c .*must be > 0"):
        sim.run(1.0, params={"s.c": -3.0})


def test_quantity_with_wrong_unit():
    with pytest.raises(ParameterError, match=r"unit 'N\.m' .* not compatible .*kg\.m2"):
        Inertia(J=gearlib.Q(1.0, "N.m"))
    J = Inertia(J=gearlib.Q(96.06, "ozf.in.s2"))
    assert J._params["J"].value == pytest.approx(0.6783327, rel=1e-6)


class _Blowup(Component):
    """x' = x^2, x(0) = 1: finite escape at t = 1."""
    x0 = Parameter(1.0)
    x = Variable("1", start="x0", state=2)

    def equations(self):
        return [der(self.x) == self.x ** 2]


def test_integration_failure_reports_time_state_and_keeps_results():
    m = Model("m")
    m.b = _Blowup()
    with pytest.raises(SimulationError) as info:
        gearlib.simulate(m, 2.0, dt=0.01)
    err = info.value
    assert 0.5 < err.time <= 1.0
    assert "b.x" in err.state and err.state["b.x"] > 1.0
    res = err.result
    assert res is not None and not res.complete
    assert res.t_end == pytest.approx(err.time)
    t = res.time[res.time < 0.9]
    np.testing.assert_allclose(res["b.x"][: len(t)], 1 / (1 - t), rtol=1e-5)
    assert "integration failed" in str(err) and "last good state" in str(err)


def test_steady_state_rejects_an_unknown_element_in_its_mode():
    """steady_state's mode is checked like a run's initial_mode: a misspelt element is named,
    with the closest element (it was ignored, and the operating point of another mode
    returned)."""
    from gearlib.components.friction import STUCK, Brake
    from gearlib.steady import steady_state

    m = Model("held")
    m.J = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.brake = Brake(mu_k=0.5, cgeo=1.0, fn_max=10.0)
    m.f = Constant(k=1.0)
    m.connect(m.J.flange_b, m.brake.flange_a)
    m.connect(m.f.y, m.brake.f_normalized)
    sim = gearlib.Simulator(m)
    with pytest.raises(ModelError, match=r"steady_state mode: 'brak' is not an element with modes "
                                         r"\(did you mean 'brake'\?\)"):
        steady_state(sim, {"brak": STUCK}, 0.0)
    with pytest.raises(ModelError, match=r"steady_state mode: brake has no mode 7"):
        steady_state(sim, {"brake": 7}, 0.0)
    # stuck, the mode has no state at all: its operating point is the rest it holds
    assert steady_state(sim, {"brake": STUCK}, 0.0)["J.w"] == 0.0


def _tanh_loaded(tau):
    from gearlib.components.loads import TanhDynamometer
    m = Model("tanh_loaded")
    m.J = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.src = ConstantTorque(tau_constant=tau)
    m.dyno = TanhDynamometer(T_set=3.0, V_d=0.5)
    m.connect(m.src.flange, m.J.flange_a)
    m.connect(m.J.flange_b, m.dyno.flange)
    return gearlib.Simulator(m)


@pytest.mark.parametrize("guess", [0.5, 5.0, 10.0, 30.0])
def test_steady_state_from_a_far_guess(guess):
    """A constant torque of 2 N m against T_set tanh(V_d w) (3 N m, 0.5 s/rad) runs steady at
    w = atanh(2/3) / 0.5 = 1.6094 rad/s. Far out on the flat part of the tanh, Newton's step
    overshoots (from 5 rad/s it used to end 'no operating point found', from 30 rad/s at
    -1.2e12 rad/s, accepted); the line search on the residual keeps every step downhill."""
    from gearlib.steady import steady_state
    w = steady_state(_tanh_loaded(2.0), {}, 0.0, guess={"J.w": guess})["J.w"]
    assert w == pytest.approx(math.atanh(2.0 / 3.0) / 0.5, rel=1e-10)


def test_steady_state_without_an_operating_point_says_where_it_stopped():
    """4 N m against a load that saturates at 3 N m: no steady speed. The error says so, with the
    state where the search stopped and the residual that is left (the acceleration, 1 rad/s2)."""
    from gearlib.steady import steady_state
    with pytest.raises(SimulationError, match=r"no operating point found .*it stopped at J\.phi = "
                                              r".*J\.w = .*residual 1 \(largest for dJ\.w/dt\)"):
        steady_state(_tanh_loaded(4.0), {}, 0.0, guess={"J.w": 2.0})

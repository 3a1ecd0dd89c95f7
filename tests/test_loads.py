"""Dynamometer loads: torque laws, sign symmetry, closed-form run-downs, support reaction,
energy, bad input."""
import math

import numpy as np
import pytest

import gearlib
from gearlib import Model, Q
from gearlib.components.loads import EddyCurrentBrake, TanhDynamometer
from gearlib.components.rotational import Fixed, Inertia
from gearlib.errors import ParameterError

J = 0.5


def rundown(load, w0=10.0, use_housing=False):
    m = Model("rundown")
    m.J = Inertia(J=J, w0=w0, phi0=0.0)
    m.load = load
    m.connect(m.J.flange_b, m.load.flange)
    if use_housing:
        m.housing = Fixed()
        m.connect(m.load.support, m.housing.flange)
    return m


SPEEDS = [-300.0, -20.0, -1.0, -0.05, 0.0, 0.05, 1.0, 20.0, 300.0]


def test_tanh_dyno_torque_law_and_sign_symmetry():
    T_set, V_d = Q(360, "lb.in").to("N.m"), 0.8
    sim = gearlib.Simulator(rundown(TanhDynamometer(T_set=T_set, V_d=V_d)))
    tau = {}
    for w in SPEEDS:
        res = sim.run(1e-3, params={"J.w0": w})
        tau[w] = res["load.tau"][0]
        assert tau[w] == pytest.approx(T_set * math.tanh(V_d * w), rel=1e-12, abs=1e-14)
        # it opposes the motion: the inertia decelerates
        assert res["J.a"][0] == pytest.approx(-tau[w] / J, rel=1e-12, abs=1e-14)
    for w in SPEEDS:
        assert tau[-w] == -tau[w]
    assert tau[300.0] == pytest.approx(T_set, rel=1e-12)  # constant-torque mode at speed
    assert tau[0.0] == 0.0


def test_tanh_dyno_rundown_closed_form():
    """J dw/dt = -T tanh(a w)  =>  sinh(a w) = sinh(a w0) exp(-a T t / J)."""
    T_set, a, w0 = 2.0, 0.5, 6.0
    res = gearlib.simulate(rundown(TanhDynamometer(T_set=T_set, V_d=a), w0=w0), 3.0,
                           rtol=1e-10, atol=1e-12, energy=True)
    w_exact = np.arcsinh(np.sinh(a * w0) * np.exp(-a * T_set * res.time / J)) / a
    np.testing.assert_allclose(res["J.w"], w_exact, rtol=1e-7, atol=1e-9)
    assert res.final("J.w") < 0.2 * w0
    lost = 0.5 * J * (w0 ** 2 - res.final("J.w") ** 2)
    assert res.final("energy.dissipated") == pytest.approx(lost, rel=1e-7)


def test_eddy_current_brake_torque_law():
    tau_nom, w_nom = 5.0, 30.0
    sim = gearlib.Simulator(rundown(EddyCurrentBrake(tau_nom=tau_nom, w_nom=w_nom)))
    for w in SPEEDS + [w_nom, -w_nom]:
        res = sim.run(1e-3, params={"J.w0": w})
        x = w / w_nom
        assert res["load.tau"][0] == pytest.approx(2 * tau_nom * x / (1 + x * x), rel=1e-12,
                                                   abs=1e-14)
        assert res["load.tau"][0] * w >= 0  # always braking
    assert sim.run(1e-3, params={"J.w0": w_nom})["load.tau"][0] == pytest.approx(tau_nom)
    assert sim.run(1e-3, params={"J.w0": -w_nom})["load.tau"][0] == pytest.approx(-tau_nom)


def test_eddy_current_rundown_closed_form():
    """x = w / w_nom: (1 + x^2)/x dx = -c dt, c = 2 tau_nom / (J w_nom)
    =>  ln x + x^2/2 = ln x0 + x0^2/2 - c t."""
    tau_nom, w_nom, w0 = 20.0, 30.0, 90.0
    res = gearlib.simulate(rundown(EddyCurrentBrake(tau_nom=tau_nom, w_nom=w_nom), w0=w0), 3.0,
                           rtol=1e-10, atol=1e-12)
    x, x0 = res["J.w"] / w_nom, w0 / w_nom
    c = 2 * tau_nom / (J * w_nom)
    np.testing.assert_allclose(np.log(x) + x ** 2 / 2, np.log(x0) + x0 ** 2 / 2 - c * res.time,
                               atol=1e-7)
    assert res.final("J.w") < w_nom  # passed the torque peak


@pytest.mark.parametrize("load", [TanhDynamometer(T_set=3.0, V_d=0.5, use_support=True),
                                  EddyCurrentBrake(tau_nom=3.0, w_nom=2.0, use_support=True)],
                         ids=["tanh", "eddy"])
def test_support_takes_the_reaction(load):
    res = gearlib.simulate(rundown(load, w0=4.0, use_housing=True), 0.5)
    np.testing.assert_allclose(res["load.support.tau"], -res["load.flange.tau"], atol=1e-14)
    assert np.all(res["load.tau"] > 0)


def test_load_on_a_moving_support_brakes_the_relative_speed():
    """Dyno between two free inertias: momentum is conserved, the relative speed decays."""
    m = Model("pair")
    m.A = Inertia(J=0.5, w0=10.0, phi0=0.0)
    m.B = Inertia(J=1.5, w0=-2.0, phi0=0.0)
    m.load = TanhDynamometer(T_set=3.0, V_d=2.0, use_support=True)
    m.connect(m.A.flange_b, m.load.flange)
    m.connect(m.load.support, m.B.flange_a)
    res = gearlib.simulate(m, 3.0, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(0.5 * res["A.w"] + 1.5 * res["B.w"], 0.5 * 10 - 1.5 * 2,
                               atol=1e-9)
    np.testing.assert_allclose(res["load.w"], res["A.w"] - res["B.w"], atol=1e-9)
    assert abs(res.final("load.w")) < 0.05


@pytest.mark.parametrize("make, pattern", [
    (lambda: TanhDynamometer(T_set=1.0, V_d=0.0), r"load\.V_d .*must be > 0"),
    (lambda: TanhDynamometer(T_set=-1.0, V_d=1.0), r"load\.T_set .*must be >= 0"),
    (lambda: EddyCurrentBrake(tau_nom=1.0, w_nom=0.0), r"load\.w_nom .*must be > 0"),
    (lambda: EddyCurrentBrake(tau_nom=-1.0, w_nom=1.0), r"load\.tau_nom .*must be >= 0"),
])
def test_bad_load_parameters(make, pattern):
    with pytest.raises(ParameterError, match=pattern):
        gearlib.Simulator(rundown(make()))


def test_units_of_the_torque_setting():
    assert TanhDynamometer(T_set=Q(360, "lb.in"), V_d=1.0)._params["T_set"].value == \
        pytest.approx(40.6745, rel=1e-5)
    with pytest.raises(ParameterError, match=r"T_set.*unit 'lb' .*not compatible"):
        TanhDynamometer(T_set=Q(360, "lb"), V_d=1.0)

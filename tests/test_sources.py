"""MSL Rotational sources (components/sources.py) and the acceleration, power and multi
sensors (components/rotational.py): closed-form runs, torque laws, energy balance, bad input.

Tolerances: IDAS with ``RTOL = 1e-10``, ``ATOL = 1e-12``. The closed forms are smooth on each
segment (the step of TorqueStep and of the Step inputs is a time event, so a segment ends
there), and the global error of such runs is a small multiple of ``RTOL`` times the scale of
the solution: the bounds are ``TOL = 1e-7`` of the scale (a thousand times ``RTOL``). A step
misplaced by one output interval (1 ms) or a wrong sign or factor in a law is off by orders of
magnitude more. Algebraic outputs (sensors, the torque a source exerts) are compared with
hand computations from the simulated states in the same sample, to round-off (1e-12). The
energy balance bound is that of test_balances.py: ``1e4 RTOL = 1e-6`` of the throughput.
"""
import math

import numpy as np
import pytest

import gearlib
from gearlib import Model
from gearlib.components.blocks import Constant, Integrator, Sine, Step
from gearlib.components.loads import EddyCurrentBrake
from gearlib.components.rotational import (AccSensor, ConstantTorque, Damper, Fixed, Inertia,
                                           MultiSensor, PowerSensor, RelAccSensor, Spring)
from gearlib.components.sources import (Accelerate, ConstantSpeed, EddyCurrentTorque,
                                        LinearSpeedDependentTorque, Position,
                                        QuadraticSpeedDependentTorque, SignTorque, Speed,
                                        TorqueStep)
from gearlib.errors import ParameterError, StructureError
from energy import audit  # tests/energy.py

RTOL, ATOL = 1e-10, 1e-12
TOL = 1e-7            # of the scale of a closed-form solution (see module docstring)
ENERGY_BOUND = 1e-6   # of the energy throughput (test_balances.py)
J = 0.5               # kg.m2


def run(m, t_end, **kw):
    res = gearlib.simulate(m, t_end, rtol=RTOL, atol=ATOL, **kw)
    assert res.complete, res.message
    return res


def on_inertia(src, w0=0.0, damper=None, signal=None, port=None, housing=False):
    """``src`` drives inertia ``J`` (start ``w0``, ``phi = 0``); optionally a damper ``d`` from
    the inertia to the ground, a signal into ``src.<port>``, and ``src``'s support on a Fixed."""
    m = Model("driven")
    m.J = Inertia(J=J, w0=w0, phi0=0.0)
    m.src = src
    m.connect(m.src.flange, m.J.flange_a)
    if damper is not None:
        m.d = Damper(d=damper)
        m.ground = Fixed()
        m.connect(m.J.flange_b, m.d.flange_b)
        m.connect(m.d.flange_a, m.ground.flange)
    if signal is not None:
        m.sig = signal
        m.connect(m.sig.y, getattr(m.src, port))
    if housing:
        m.housing = Fixed()
        m.connect(m.src.support, m.housing.flange)
    return m


def close(actual, expected, scale=None, tol=TOL):
    scale = np.max(np.abs(expected)) if scale is None else scale
    err = np.max(np.abs(np.asarray(actual) - expected)) / scale
    assert err <= tol, f"deviation {err:.3e} of the scale {scale:.4g} (bound {tol:.0e})"


def check_energy(res):
    """``E(t) - E(0) = supplied(t) - dissipated(t)`` to ENERGY_BOUND of the throughput; returns
    the throughput [J]."""
    residual, scale = audit(res)
    err = residual / scale
    assert err <= ENERGY_BOUND, f"energy residual {err:.3e} of the throughput {scale:.4g} J"
    return scale


# ---- TorqueStep -------------------------------------------------------------------------------
STEP = dict(step_torque=2.0, offset_torque=0.5, start_time=0.3141)  # N.m, N.m, s (off the grid)


def test_torque_step_on_a_free_inertia_is_piecewise_linear():
    """``J dw/dt = offset + step [t >= t0]``: ``w`` piecewise linear with the kink at exactly
    ``start_time`` (``phi`` piecewise quadratic); a kink misplaced by ``dt`` would be off by
    ``step dt / J = 4e-3`` rad/s."""
    res = run(on_inertia(TorqueStep(**STEP)), 1.0)
    t, t0 = res.time, STEP["start_time"]
    after = np.clip(t - t0, 0.0, None)
    w = (STEP["offset_torque"] * t + STEP["step_torque"] * after) / J
    phi = (STEP["offset_torque"] * t ** 2 + STEP["step_torque"] * after ** 2) / (2 * J)
    close(res["J.w"], w)
    close(res["J.phi"], phi)
    tau1, tau2 = STEP["offset_torque"], STEP["offset_torque"] + STEP["step_torque"]
    np.testing.assert_array_equal(res["src.tau"][t < t0], tau1)
    np.testing.assert_array_equal(res["src.tau"][t > t0], tau2)
    # the step is a time event at exactly start_time: the results hold both of its limits there
    at = np.nonzero(t == t0)[0]
    assert list(res["src.tau"][at]) == [tau1, tau2]
    np.testing.assert_array_equal(res["src.flange.tau"], -res["src.tau"])


def test_torque_step_into_a_damper_with_support_on_a_fixed_balances_energy():
    """With a damper ``d``: ``w = tau/d + (w(ts) - tau/d) exp(-d (t - ts) / J)`` on each piece.
    The supplied work is ``offset phi(t0) + (offset + step) (phi(t) - phi(t0))``, and work in =
    kinetic + dissipated; the Fixed support takes the reaction ``-flange.tau``."""
    d = 0.8
    res = run(on_inertia(TorqueStep(use_support=True, **STEP), damper=d, housing=True), 2.0,
              energy=True)
    t, t0 = res.time, STEP["start_time"]
    tau1, tau2 = STEP["offset_torque"], STEP["offset_torque"] + STEP["step_torque"]
    w_t0 = tau1 / d * (1 - math.exp(-d * t0 / J))
    w = np.where(t < t0, tau1 / d * (1 - np.exp(-d * t / J)),
                 tau2 / d + (w_t0 - tau2 / d) * np.exp(-d * np.clip(t - t0, 0, None) / J))
    close(res["J.w"], w)
    np.testing.assert_array_equal(res["src.support.tau"], -res["src.flange.tau"])
    phi = res["J.phi"]
    phi_t0 = phi[t == t0][0]  # the step is a time event: the results have a sample there
    work = np.where(t < t0, tau1 * phi, tau1 * phi_t0 + tau2 * (phi - phi_t0))
    scale = check_energy(res)
    close(res["energy.supplied"], work)
    kinetic = 0.5 * J * res["J.w"] ** 2
    close(res["energy.supplied"] - res["energy.dissipated"], kinetic, scale=scale,
          tol=ENERGY_BOUND)


# ---- speed-dependent torques --------------------------------------------------------------------
W_NOM = 10.0


@pytest.mark.parametrize("direction, tau_nominal, w0", [(False, -2.0, 6.0), (True, -2.0, -6.0),
                                                        (True, -2.0, 6.0)])
def test_linear_speed_dependent_torque_closed_form(direction, tau_nominal, w0):
    """``J dw/dt = tau_nominal w / w_nominal`` (torque_direction=False) or ``tau_nominal |w| /
    w_nominal`` (True): ``w = w0 exp(lambda t)`` with ``lambda = tau_nominal s / (J
    w_nominal)``, ``s = 1``, or ``s = sign(w0)`` with torque_direction (a load in the positive
    direction drives a negative rotation: the speed grows in magnitude)."""
    src = LinearSpeedDependentTorque(tau_nominal=tau_nominal, w_nominal=W_NOM,
                                     torque_direction=direction)
    res = run(on_inertia(src, w0=w0), 2.0)
    s = math.copysign(1.0, w0) if direction else 1.0
    w = w0 * np.exp(tau_nominal * s * res.time / (J * W_NOM))
    close(res["J.w"], w)
    x = res["src.w"] / W_NOM
    np.testing.assert_allclose(res["src.tau"], tau_nominal * (np.abs(x) if direction else x),
                               rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("direction, w0", [(False, 6.0), (False, -6.0), (True, 6.0),
                                           (True, -6.0)])
def test_quadratic_speed_dependent_torque_closed_form(direction, w0):
    """``tau_nominal = -k w_nominal^2 < 0``, ``c = k / J``: torque_direction=True, ``dw/dt =
    -c w^2``, ``w = w0 / (1 + c w0 t)`` (for ``w0 < 0`` the speed grows in magnitude);
    torque_direction=False, ``dw/dt = -c w |w|``, ``w = w0 / (1 + c |w0| t)`` (a decay both
    ways)."""
    tau_nominal = -2.0
    src = QuadraticSpeedDependentTorque(tau_nominal=tau_nominal, w_nominal=W_NOM,
                                        torque_direction=direction)
    res = run(on_inertia(src, w0=w0), 2.0)
    c = -tau_nominal / W_NOM ** 2 / J
    w = w0 / (1 + c * (w0 if direction else abs(w0)) * res.time)
    close(res["J.w"], w)
    assert abs(res.final("J.w")) > abs(w0) if direction and w0 < 0 else \
        abs(res.final("J.w")) < abs(w0)


def test_sign_torque_exp_regularisation_closed_form():
    """MSL's ``2 / (1 + exp(-w / (0.01 w0))) - 1 = tanh(w / s)``, ``s = 0.02 w0``: ``J dw/dt = T
    tanh(w / s)`` has ``sinh(w / s) = sinh(w(0) / s) exp(T t / (J s))``."""
    T, w_reg, w_init = -2.0, 50.0, 6.0
    res = run(on_inertia(SignTorque(tau_nominal=T, w0=w_reg), w0=w_init), 3.0)
    s = 0.02 * w_reg
    w = s * np.arcsinh(np.sinh(w_init / s) * np.exp(T * res.time / (J * s)))
    close(res["J.w"], w)
    assert res.final("J.w") < 0.05 * w_init


SPEEDS = [-3.0, -0.1, -0.07, -0.02, 0.0, 0.02, 0.07, 0.1, 3.0]


@pytest.mark.parametrize("reg", ["exp", "sine", "linear", "cosine"])
def test_sign_torque_regularisations(reg):
    """The torque at the start of a run from each speed, against MSL's definitions."""
    T, w_reg = 1.5, 0.1
    sim = gearlib.Simulator(on_inertia(SignTorque(tau_nominal=T, w0=w_reg, reg=reg)))
    for w in SPEEDS:
        tau = sim.run(1e-3, params={"J.w0": w})["src.tau"][0]
        x = w / w_reg
        with np.errstate(over="ignore"):  # exp(3000) = inf: MSL's formula is then -1
            exp_form = 2 / (1 + np.exp(-w / (0.01 * w_reg))) - 1
        inner = {"exp": exp_form,
                 "sine": math.sin(math.pi / 2 * x),
                 "linear": x,
                 "cosine": math.copysign(1.0, w) * (1 - math.cos(math.pi / 2 * x)) if w else 0.0}
        expected = T * (inner[reg] if (abs(w) < w_reg or reg == "exp") else math.copysign(1, w))
        assert tau == pytest.approx(expected, rel=1e-12, abs=1e-14), (reg, w)


def test_eddy_current_torque_is_the_eddy_current_brake_law():
    """Same law as loads.EddyCurrentBrake (MSL's parameter names), braking, its loss is the lost
    kinetic energy."""
    tau_n, w_n = 4.0, 3.0
    sim_a = gearlib.Simulator(on_inertia(EddyCurrentTorque(tau_nominal=tau_n, w_nominal=w_n)))
    sim_b = gearlib.Simulator(on_inertia(EddyCurrentBrake(tau_nom=tau_n, w_nom=w_n)))
    for w in [-9.0, -3.0, -0.5, 0.0, 0.5, 3.0, 9.0]:
        a = sim_a.run(1e-3, params={"J.w0": w})["src.tau"][0]
        b = sim_b.run(1e-3, params={"J.w0": w})["src.tau"][0]
        x = w / w_n
        assert a == b == pytest.approx(2 * tau_n * x / (1 + x * x), rel=1e-12, abs=1e-14)
        assert a * w >= 0  # braking: flange.tau = tau opposes the motion
    res = run(on_inertia(EddyCurrentTorque(tau_nominal=tau_n, w_nominal=w_n), w0=9.0), 1.0,
              energy=True)
    lost = 0.5 * J * (81.0 - res["J.w"] ** 2)
    close(res["energy.dissipated"], lost)
    check_energy(res)


# ---- motion sources ----------------------------------------------------------------------------
def test_constant_speed_drives_a_damper():
    """``w = w_fixed`` into a damper on a Fixed: ``tau = d w_fixed``; the source supplies what
    the damper dissipates, ``d w_fixed^2 t``."""
    w_fixed, d = 3.0, 0.7
    m = Model("cs")
    m.src = ConstantSpeed(w_fixed=w_fixed, use_support=True)
    m.d = Damper(d=d)
    m.ground = Fixed()
    m.housing = Fixed()
    m.connect(m.src.flange, m.d.flange_b)
    m.connect(m.d.flange_a, m.ground.flange)
    m.connect(m.src.support, m.housing.flange)
    res = run(m, 1.0, energy=True)
    np.testing.assert_allclose(res["src.tau"], d * w_fixed, rtol=1e-12)
    np.testing.assert_allclose(res["d.w_rel"], w_fixed, rtol=1e-12)
    close(res["src.phi"], w_fixed * res.time)
    close(res["energy.supplied"], d * w_fixed ** 2 * res.time)
    check_energy(res)


def test_speed_filtered_follows_a_step_through_the_first_order_filter():
    """MSL Speed (exact=False): ``der(w) = w_crit (w_ref - w)``, so a step of height ``h`` at
    ``t0`` gives ``w = h (1 - exp(-w_crit (t - t0)))``, ``phi = h (tau - (1 - exp(-w_crit
    tau)) / w_crit)``, ``tau = t - t0``; the source exerts ``J der(w)`` on the inertia."""
    h, t0, f_crit = 3.0, 0.1, 2.0
    res = run(on_inertia(Speed(f_crit=f_crit), signal=Step(height=h, start_time=t0),
                         port="w_ref"), 1.5)
    wc = 2 * math.pi * f_crit
    tau = np.clip(res.time - t0, 0, None)
    close(res["J.w"], h * (1 - np.exp(-wc * tau)))
    close(res["J.phi"], h * (tau - (1 - np.exp(-wc * tau)) / wc))
    np.testing.assert_allclose(res["src.tau"], J * wc * (res["src.w_ref"] - res["J.w"]),
                               rtol=1e-12, atol=1e-12 * J * wc * h)
    np.testing.assert_allclose(res["src.a"], res["J.a"], rtol=1e-12, atol=1e-12 * wc * h)


def test_position_filtered_follows_a_step_through_the_bessel_filter():
    """MSL Position (exact=False): ``phi'' = (w_crit^2 (phi_ref - phi) - af w_crit phi') / bf``,
    poles ``-sigma +- i omega``, ``sigma = af w_crit / (2 bf)``, ``omega^2 = w_crit^2 / bf -
    sigma^2``: the step response ``h (1 - exp(-sigma tau) (cos omega tau + sigma / omega sin
    omega tau))``."""
    h, t0, f_crit = 1.2, 0.05, 3.0
    res = run(on_inertia(Position(f_crit=f_crit), signal=Step(height=h, start_time=t0),
                         port="phi_ref"), 1.0)
    af, bf = 1.3617, 0.6180
    wc = 2 * math.pi * f_crit
    sigma = af * wc / (2 * bf)
    omega = math.sqrt(wc ** 2 / bf - sigma ** 2)
    tau = np.clip(res.time - t0, 0, None)
    phi = h * (1 - np.exp(-sigma * tau) * (np.cos(omega * tau) + sigma / omega
                                          * np.sin(omega * tau)))
    close(res["J.phi"], phi)
    w = h * np.exp(-sigma * tau) * (sigma ** 2 / omega + omega) * np.sin(omega * tau)
    close(res["J.w"], w, scale=np.max(np.abs(w)))


def test_speed_exact_follows_an_integrator_state():
    """exact=True with ``w_ref`` the output of an Integrator of a constant ``k``: the inertia's
    speed is exactly ``k t`` and the source exerts ``J k``."""
    k = 2.0
    m = on_inertia(Speed(exact=True), signal=Integrator(), port="w_ref")
    m.c = Constant(k=k)
    m.connect(m.c.y, m.sig.u)
    res = run(m, 1.0, energy=True)
    close(res["J.w"], k * res.time)
    np.testing.assert_allclose(res["src.tau"], J * k, rtol=1e-12)
    check_energy(res)


def test_speed_exact_into_a_damper_follows_any_input():
    """No inertia on the flange: no derivative of the input is needed, so a sine works;
    ``w = w_ref`` and ``tau = d w_ref`` in every sample."""
    d = 0.7
    m = Model("speed_damper")
    m.src = Speed(exact=True)
    m.sig = Sine(amplitude=2.0, f=1.5)
    m.d = Damper(d=d)
    m.ground = Fixed()
    m.connect(m.sig.y, m.src.w_ref)
    m.connect(m.src.flange, m.d.flange_b)
    m.connect(m.d.flange_a, m.ground.flange)
    res = run(m, 1.0, energy=True)
    w_ref = 2.0 * np.sin(2 * math.pi * 1.5 * res.time)
    np.testing.assert_allclose(res["d.w_rel"], w_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["src.tau"], d * w_ref, rtol=0, atol=1e-12)
    close(res["src.phi"], 2.0 / (2 * math.pi * 1.5) * (1 - np.cos(2 * math.pi * 1.5 * res.time)))
    check_energy(res)


def test_position_exact_holds_a_constant_angle():
    """exact=True with a constant ``phi_ref``: the flange stays at ``phi_ref`` and a spring to an
    inertia at rest at 0 oscillates, ``phi_J = phi_ref (1 - cos(sqrt(c / J) t))``, held by the
    torque of the stretched spring."""
    phi_ref, c = 0.7, 3.0
    m = Model("position_spring")
    m.src = Position(exact=True)
    m.sig = Constant(k=phi_ref)
    m.s = Spring(c=c)
    m.J = Inertia(J=J, phi0=0.0, w0=0.0)
    m.connect(m.sig.y, m.src.phi_ref)
    m.connect(m.src.flange, m.s.flange_a)
    m.connect(m.s.flange_b, m.J.flange_a)
    res = run(m, 2.0)
    np.testing.assert_array_equal(res["src.flange.phi"], phi_ref)
    close(res["J.phi"], phi_ref * (1 - np.cos(math.sqrt(c / J) * res.time)))
    # the spring's flange_a carries -c (phi_J - phi_ref), the source's flange the opposite:
    # tau = -src.flange.tau = c (phi_ref - phi_J)
    np.testing.assert_allclose(res["src.tau"], c * (phi_ref - res["J.phi"]), rtol=1e-12,
                               atol=1e-12)


def test_accelerate_follows_the_input():
    """``a = A sin(W t)`` from rest: ``w = A (1 - cos W t) / W``, ``phi = A (t - sin(W t) / W) /
    W``; the source exerts ``J a``."""
    A, f = 3.0, 2.0
    W = 2 * math.pi * f
    res = run(on_inertia(Accelerate(use_support=True), signal=Sine(amplitude=A, f=f),
                         port="a_ref", housing=True), 1.3, energy=True)
    t = res.time
    close(res["J.w"], A * (1 - np.cos(W * t)) / W)
    close(res["J.phi"], A * (t - np.sin(W * t) / W) / W)
    np.testing.assert_allclose(res["src.tau"], J * A * np.sin(W * t), rtol=0, atol=1e-9 * J * A)
    check_energy(res)


# ---- energy balance of sources with the support on a Fixed ---------------------------------------
@pytest.mark.parametrize("make, signal, port", [
    (lambda: TorqueStep(use_support=True, **STEP), None, None),
    (lambda: LinearSpeedDependentTorque(tau_nominal=1.5, w_nominal=4.0, use_support=True,
                                        torque_direction=False), None, None),
    (lambda: QuadraticSpeedDependentTorque(tau_nominal=-1.5, w_nominal=1.0, use_support=True,
                                           torque_direction=False), None, None),
    (lambda: SignTorque(tau_nominal=1.5, w0=0.5, use_support=True), None, None),
    (lambda: Speed(f_crit=3.0, use_support=True), lambda: Step(height=4.0, start_time=0.2),
     "w_ref"),
    (lambda: Position(f_crit=3.0, use_support=True), lambda: Step(height=2.0, start_time=0.2),
     "phi_ref"),
], ids=["TorqueStep", "Linear", "Quadratic", "Sign", "Speed", "Position"])
def test_energy_balance_with_support_on_a_fixed(make, signal, port):
    """Work in = kinetic + dissipated (a damper to the ground), to 1e-6 of the throughput; the
    source exchanges a sizeable share of it (the quadratic one as a load: negative supply), so
    the balance is not satisfied trivially."""
    res = run(on_inertia(make(), w0=3.0, damper=0.4, signal=signal and signal(), port=port,
                         housing=True), 2.0, energy=True)
    scale = check_energy(res)
    assert np.max(np.abs(res["energy.supplied"])) > 0.2 * scale
    np.testing.assert_allclose(res["src.support.tau"], -res["src.flange.tau"], rtol=1e-15,
                               atol=1e-15 * np.max(np.abs(res["src.tau"])))


# ---- sensors ------------------------------------------------------------------------------------
def test_power_multi_and_acceleration_sensors():
    """ConstantTorque T -> MultiSensor -> PowerSensor -> inertia with a damper: the cut torque is
    ``T`` (flange_a.tau of each sensor), ``w = T/d (1 - exp(-d t / J))``, ``power = T w`` from
    flange_a to flange_b, ``a = der(w) = (T - d w) / J``; a RelAccSensor from the inertia to a
    Fixed reads ``0 - a``."""
    T, d = 2.0, 0.8
    m = Model("sensors")
    m.src = ConstantTorque(tau_constant=T)
    m.multi = MultiSensor()
    m.power = PowerSensor()
    m.J = Inertia(J=J, w0=0.0, phi0=0.0)
    m.d = Damper(d=d)
    m.ground = Fixed()
    m.acc = AccSensor()
    m.rel = RelAccSensor()
    m.connect(m.src.flange, m.multi.flange_a)
    m.connect(m.multi.flange_b, m.power.flange_a)
    m.connect(m.power.flange_b, m.J.flange_a)
    m.connect(m.J.flange_b, m.d.flange_b)
    m.connect(m.d.flange_a, m.ground.flange)
    m.connect(m.acc.flange, m.J.flange_b)
    m.connect(m.rel.flange_a, m.J.flange_b)
    m.connect(m.rel.flange_b, m.ground.flange)
    res = run(m, 1.5)
    w = T / d * (1 - np.exp(-d * res.time / J))
    close(res["J.w"], w)
    np.testing.assert_allclose(res["multi.tau"], T, rtol=1e-12)
    np.testing.assert_allclose(res["multi.w"], res["J.w"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["power.power"], T * res["J.w"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res["multi.power"], res["power.power"], rtol=1e-12, atol=1e-12)
    close(res["power.power"], T * w)
    np.testing.assert_allclose(res["acc.a"], (T - d * res["J.w"]) / J, rtol=1e-12, atol=1e-12)
    close(res["acc.a"], T / J * np.exp(-d * res.time / J))
    np.testing.assert_allclose(res["rel.a_rel"], -res["acc.a"], rtol=0, atol=1e-12)


# ---- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize("make, pattern", [
    (lambda: LinearSpeedDependentTorque(tau_nominal=1.0, w_nominal=0.0),
     r"src\.w_nominal \(LinearSpeedDependentTorque 'src'\) = 0 \[rad/s\] must be > 0"),
    (lambda: QuadraticSpeedDependentTorque(tau_nominal=1.0, w_nominal=-2.0),
     r"src\.w_nominal \(QuadraticSpeedDependentTorque 'src'\) = -2 \[rad/s\] must be > 0"),
    (lambda: EddyCurrentTorque(tau_nominal=1.0, w_nominal=0.0),
     r"src\.w_nominal \(EddyCurrentTorque 'src'\) = 0 \[rad/s\] must be > 0"),
    (lambda: EddyCurrentTorque(tau_nominal=-1.0, w_nominal=1.0),
     r"src\.tau_nominal \(EddyCurrentTorque 'src'\) = -1 \[N\.m\] must be >= 0"),
    (lambda: SignTorque(tau_nominal=1.0, w0=0.0), r"src\.w0 \(SignTorque 'src'\) = 0 \[rad/s\] must be > 0"),
    (lambda: Speed(f_crit=0.0), r"src\.f_crit \(Speed 'src'\) = 0 \[Hz\] must be > 0"),
    (lambda: Position(f_crit=-5.0), r"src\.f_crit \(Position 'src'\) = -5 \[Hz\] must be > 0"),
    (lambda: Speed(exact=True, w_start=1.0), r"Speed 'src': w_start set with exact=True.*"
                                             r"exact=False"),
    (lambda: Position(exact=True, phi_start=1.0), r"Position 'src': phi_start set with exact"),
])
def test_bad_parameter_values_name_the_component_and_parameter(make, pattern):
    port = {Speed: "w_ref", Position: "phi_ref"}
    src = make()
    signal = Constant(k=1.0) if type(src) in port else None
    with pytest.raises(ParameterError, match=pattern):
        gearlib.Simulator(on_inertia(src, signal=signal, port=port.get(type(src))))


@pytest.mark.parametrize("make, pattern", [
    (lambda: SignTorque(tau_nominal=1.0, reg="tanh"), r"SignTorque: option reg = 'tanh' is not "
                                                      r"one of \['exp', 'sine'"),
    (lambda: LinearSpeedDependentTorque(tau_nominal=1.0, w_nominal=1.0, torque_direction="yes"),
     r"option torque_direction = 'yes' is not one of \[True, False\]"),
    (lambda: Speed(exact=1.5), r"option exact = 1.5 is not one of \[False, True\]"),
])
def test_bad_options(make, pattern):
    with pytest.raises(ParameterError, match=pattern):
        make()


@pytest.mark.parametrize("src, signal, port, state", [
    (Speed, Sine, "w_ref", "J.w"), (Speed, Step, "w_ref", "J.w"),
    (Position, Sine, "phi_ref", "J.phi"),
])
def test_exact_source_whose_input_needs_a_derivative(src, signal, port, state):
    """An inertia driven exactly by a signal needs the signal's derivative: the StructureError
    names the source, the state and the remedy exact=False."""
    m = on_inertia(src(exact=True), signal=signal(), port=port)
    with pytest.raises(StructureError) as info:
        gearlib.simulate(m, 1.0)
    msg = str(info.value)
    assert f"{src.__name__} 'src' has exact=True: src.{port} sets {state}" in msg
    assert "Use exact=False" in msg
    # the filtered source runs
    assert gearlib.simulate(on_inertia(src(), signal=signal(), port=port), 0.1).complete

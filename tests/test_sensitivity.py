"""Exact sensitivities through stick-slip events: closed forms, finite differences, forward vs
adjoint."""
import functools
import math
import re

import numpy as np
import pytest

import gearlib
from gearlib.errors import GearlibError
from gearlib.sensitivity import (ADJOINT_CHECK_TOL, Sensitivity, at, crossing, integral, maximum,
                                 minimum, parse)
from gearlib.systems.msl import coupled_clutches
from benchmarks.sens_cases import WRT20  # the sensitivity benchmark's 20 parameters

from test_friction import two_inertias


def _lockup(params=None):
    sim = gearlib.Simulator(two_inertias(), rtol=1e-11, atol=1e-13)
    return sim, sim.run(3.0, params=params, tape=True)


def test_lock_time_and_final_speed_derivatives_match_the_closed_form():
    """t_lock = w0 J1 J2 / (T (J1 + J2)), T = mu fn cgeo; after the lock w = J1 w0 / (J1 + J2)."""
    J1, J2, w0, mu, fn = 1.0, 2.0, 10.0, 0.5, 10.0
    sim, res = _lockup()
    w_lock = J1 * w0 / (J1 + J2)
    outs = [at("J2.w", 2.5), crossing("J2.w", 0.5 * w_lock, 0.0, 3.0)]
    wrt = ["c.mu_k", "J2.J", "J1.w0"]
    for mode in ("forward", "adjoint"):
        r = Sensitivity(sim, res, outs, wrt).run(mode)
        d = r["J2.w@2.5"]["d"]
        assert d["J2.J"] == pytest.approx(-J1 * w0 / (J1 + J2) ** 2, rel=1e-8)
        assert d["J1.w0"] == pytest.approx(J1 / (J1 + J2), rel=1e-8)
        assert abs(d["c.mu_k"]) < 1e-9
        # J2 accelerates at T / J2 until the lock: the crossing of the fixed level L is at
        # t = L J2 / T, so dt/dmu = -t/mu, dt/dJ2 = L/T, dt/dw0 = 0
        T = mu * fn
        L = 0.5 * w_lock
        tc = L * J2 / T
        c = r[next(k for k in r if k.startswith("cross"))]
        assert c["value"] == pytest.approx(tc, rel=1e-9)
        assert c["d"]["c.mu_k"] == pytest.approx(-tc / mu, rel=1e-7)
        assert c["d"]["J2.J"] == pytest.approx(L / T, rel=1e-7)
        assert abs(c["d"]["J1.w0"]) < 1e-9


def test_extrema_match_the_closed_form():
    """An inertia J from w0 driven by A sin(2 pi f t): w = w0 + A (1 - cos 2 pi f t) / (2 pi f J).
    Its maximum (t = 1/(2f)) is w0 + A / (pi f J), inside the window; the minimum over a window
    around t = 1/f is w0 (a stationary point too), and over a window that starts at 0, where w
    rises, the minimum sits on the window's edge."""
    from gearlib import Model
    from gearlib.components.blocks import Sine
    from gearlib.components.rotational import Inertia, Torque

    J, w0, A, f = 0.5, 1.0, 2.0, 1.0
    m = Model("sine_driven")
    m.J = Inertia(J=J, phi0=0.0, w0=w0)
    m.drive = Torque()
    m.src = Sine(amplitude=A, f=f)
    m.connect(m.drive.flange, m.J.flange_a)
    m.connect(m.src.y, m.drive.tau)
    sim = gearlib.Simulator(m, rtol=1e-10, atol=1e-12, dt=0.01)
    res = sim.run(1.5, tape=True)
    outs = [maximum("J.w", 0.0, 1.5), minimum("J.w", 0.6, 1.4), minimum("J.w", 0.0, 0.3)]
    wrt = ["J.J", "src.amplitude", "src.f", "J.w0"]
    for mode in ("forward", "adjoint"):
        r = Sensitivity(sim, res, outs, wrt).run(mode)
        mx, mn, edge = (r[o.name] for o in outs)
        assert mx["value"] == pytest.approx(w0 + A / (math.pi * f * J), rel=1e-9)
        assert mx["d"]["J.J"] == pytest.approx(-A / (math.pi * f * J ** 2), rel=1e-7)
        assert mx["d"]["src.amplitude"] == pytest.approx(1.0 / (math.pi * f * J), rel=1e-7)
        assert mx["d"]["src.f"] == pytest.approx(-A / (math.pi * f ** 2 * J), rel=1e-7)
        assert mx["d"]["J.w0"] == pytest.approx(1.0, rel=1e-9)
        assert mn["value"] == pytest.approx(w0, rel=1e-9)
        for w in ("J.J", "src.amplitude", "src.f"):
            assert abs(mn["d"][w]) < 1e-7, w
        assert mn["d"]["J.w0"] == pytest.approx(1.0, rel=1e-9)
        assert edge["value"] == pytest.approx(w0, rel=1e-12)
        assert edge["d"]["J.w0"] == pytest.approx(1.0, rel=1e-9)


def _clutch_into_a_damped_inertia(mu=0.5):
    """J1 (1 kg m2, 10 rad/s) -> a clutch slipping at mu fn cgeo = 10 mu N m -> J2 (1 kg m2),
    a damper (2 N m s/rad) from J2 to the ground."""
    from gearlib import Model
    from gearlib.components.blocks import Constant
    from gearlib.components.friction import Clutch
    from gearlib.components.rotational import Damper, Fixed, Inertia

    m = Model("kink")
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=10.0)
    m.c = Clutch(mu_k=mu, cgeo=1.0, fn_max=10.0)
    m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.d = Damper(d=2.0)
    m.g = Fixed()
    m.f = Constant(k=1.0)
    for a, b in ((m.J1.flange_b, m.c.flange_a), (m.c.flange_b, m.J2.flange_a),
                 (m.J2.flange_b, m.d.flange_a), (m.d.flange_b, m.g.flange)):
        m.connect(a, b)
    m.connect(m.f.y, m.c.f_normalized)
    return m


@pytest.mark.parametrize("later", [False, True])
def test_an_extremum_on_an_event_moves_with_the_event(later):
    """J2's speed peaks where the clutch locks (a kink: it rises while the clutch slides,
    w2 = (T/d)(1 - exp(-d t/J2)), and decays after, the pair on the damper), so max(J2.w) is
    w2(t_l(p)) and its derivative is the total one, ``dw2/dp + w2'(t_l) dt_l/dp``, with t_l from
    F = w1(0) - T t/J1 - w2(t) = 0 (``dt_l/dp = -F_p/F_t``), T = 10 mu_k. Forward and adjoint,
    with the maximum read at the end of the sliding segment (the last output) and at the start of
    the stuck one (``later``: another output after it). Without the term the derivatives were
    4.76261 and -0.36172 (the fixed-time sensitivity) against 3.85608 and -0.34533."""
    from scipy.optimize import brentq

    J1, J2, d, w0, mu = 1.0, 1.0, 2.0, 10.0, 0.5
    T = 10.0 * mu
    w2 = lambda t: (T / d) * (1.0 - math.exp(-d * t / J2))                     # noqa: E731
    t_l = brentq(lambda t: w0 - T * t / J1 - w2(t), 1e-9, w0 * J1 / T)
    e = math.exp(-d * t_l / J2)
    w2dot = (T / J2) * e
    F_t = -T / J1 - w2dot
    dw2 = {"T": (1.0 - e) / d, "J2": -(T * t_l / J2 ** 2) * e}
    F_p = {"T": -t_l / J1 - dw2["T"], "J2": -dw2["J2"]}
    total = {p: dw2[p] + w2dot * (-F_p[p] / F_t) for p in ("T", "J2")}
    expect = {"c.mu_k": 10.0 * total["T"], "J2.J": total["J2"]}

    sim = gearlib.Simulator(_clutch_into_a_damped_inertia(mu), rtol=1e-11, atol=1e-13)
    res = sim.run(3.0, tape=True)
    assert [e.time for e in res.events] == [pytest.approx(t_l, abs=1e-8)]
    outs = [maximum("J2.w", 0.0, 3.0)] + ([at("J1.w", 2.5)] if later else [])
    for mode in ("forward", "adjoint"):
        r = Sensitivity(sim, res, outs, list(expect)).run(mode)[outs[0].name]
        assert r["value"] == pytest.approx(w2(t_l), rel=1e-9)
        for p, v in expect.items():
            assert r["d"][p] == pytest.approx(v, rel=1e-7), (mode, p)


def test_an_extremum_on_a_breakpoint_moves_with_it():
    """An inertia J with a damper d to the ground, driven by a torque T that a step switches off
    at t_s: w = (T/d)(1 - exp(-d t/J)) rises until t_s and decays after, so max(w) = w(t_s) and
    d max/d t_s = w'(t_s) = (T/J) exp(-d t_s/J) (the speed before t_s does not depend on t_s),
    forward and adjoint."""
    from gearlib import Model
    from gearlib.components.blocks import Step
    from gearlib.components.rotational import Damper, Fixed, Inertia, Torque

    J, d, T, t_s = 2.0, 1.0, 3.0, 0.7
    m = Model("breakpoint_kink")
    m.J = Inertia(J=J, phi0=0.0, w0=0.0)
    m.drive = Torque()
    m.src = Step(height=-T, offset=T, start_time=t_s)
    m.d = Damper(d=d)
    m.g = Fixed()
    m.connect(m.drive.flange, m.J.flange_a)
    m.connect(m.src.y, m.drive.tau)
    m.connect(m.J.flange_b, m.d.flange_a)
    m.connect(m.d.flange_b, m.g.flange)
    sim = gearlib.Simulator(m, rtol=1e-11, atol=1e-13)
    res = sim.run(2.0, tape=True)
    outs = [maximum("J.w", 0.0, 2.0), minimum("J.w", 0.5, 1.5)]
    for mode in ("forward", "adjoint"):
        r = Sensitivity(sim, res, outs, ["src.start_time", "src.offset"]).run(mode)
        mx = r[outs[0].name]
        assert mx["value"] == pytest.approx((T / d) * (1 - math.exp(-d * t_s / J)), rel=1e-9)
        assert mx["d"]["src.start_time"] == pytest.approx((T / J) * math.exp(-d * t_s / J),
                                                          rel=1e-7), mode
        # the minimum over [0.5, 1.5] s sits on the window's edge at 1.5 s: no switch there
        mn = r[outs[1].name]
        w_s = (T / d) * (1 - math.exp(-d * t_s / J))
        assert mn["value"] == pytest.approx(w_s * math.exp(-d * (1.5 - t_s) / J), rel=1e-9)
        assert mn["d"]["src.start_time"] == pytest.approx(
            (T / J) * math.exp(-d * t_s / J) * math.exp(-d * (1.5 - t_s) / J)
            + w_s * (d / J) * math.exp(-d * (1.5 - t_s) / J), rel=1e-7), mode


CC_PARAMS = {"clutch1.peak": 1.1, "J3.J": 1.0, "sin1.amplitude": 10.0, "J1.w0": 10.0,
             "clutch1.fn_max": 20.0}
# J3 slows through 2.7 rad/s at ~1.08 s, after clutch2 and clutch1 have locked (0.71, 0.79,
# 0.91 s) and clutch1 has broken away twice (0.83, 1.00 s)
CC_OUTPUTS = [at("J4.w", 1.45), integral("J1.w", 0.0, 1.2), maximum("J3.w", 0.9, 1.5),
              minimum("clutch1.w_rel", 0.0, 0.5), crossing("J3.w", 2.7, 1.0, 1.2)]


def _cc(params=None):
    sim = gearlib.Simulator(coupled_clutches(), rtol=1e-12, atol=1e-14, dt=5e-4)
    return sim, sim.run(1.5, params=params, tape=True)


@pytest.fixture(scope="module")
def cc_derivatives():
    sim, res = _cc()
    assert sum(e.to_mode == 0 for e in res.events) >= 3 and sum(e.from_mode == 0 for e in res.events) >= 2
    fwd = Sensitivity(sim, res, CC_OUTPUTS, list(CC_PARAMS)).run("forward")
    adj = Sensitivity(sim, res, CC_OUTPUTS, list(CC_PARAMS)).run("adjoint")
    return fwd, adj


def test_forward_and_adjoint_agree_through_locks_and_unlocks(cc_derivatives):
    fwd, adj = cc_derivatives
    for name in fwd:
        scale = max(abs(v) for v in fwd[name]["d"].values())
        for w in CC_PARAMS:
            assert abs(fwd[name]["d"][w] - adj[name]["d"][w]) <= 1e-8 * scale, (name, w)


def test_slip_coordinates_are_a_change_of_coordinates_only(monkeypatch):
    """The sensitivity integrators of a slipping mode take its slip speeds as coordinates
    (``y = T x``, gearlib.sensitivity.maps.slip_coordinates): in the CoupledClutches with clutch1 sliding
    forward and the others free, T's rows reproduce the slip speed of the mode's invariant,
    and the derivatives through all locks and unlocks are the same with and without them, to
    the integrators' tolerance (rtol 1e-12; measured: 2.1e-11 of each output's largest)."""
    import casadi as ca
    import gearlib.sensitivity.maps as maps

    sim, res = _cc()
    combo = tuple(1 if el.name == "clutch1" else 2 for el in sim.modes.flat.mode_elements)
    dae = sim.modes.dae(combo)
    T = maps.slip_coordinates(dae)
    k = dae.inv_labels.index("w_rel >= 0")
    x = np.random.default_rng(1).normal(size=dae.nx)
    w_rel = float(ca.Function("g", [dae.x], [dae.inv[k]])(x))
    assert T is not None and w_rel in [pytest.approx(v, rel=1e-14) for v in T @ x]
    with_t = Sensitivity(sim, res, CC_OUTPUTS, list(CC_PARAMS)).run("forward")
    monkeypatch.setattr(maps, "SLIP_COORDINATES", False)
    sim0, res0 = _cc()
    without = Sensitivity(sim0, res0, CC_OUTPUTS, list(CC_PARAMS)).run("forward")
    for name in with_t:
        scale = max(abs(v) for v in without[name]["d"].values())
        for w in CC_PARAMS:
            assert abs(with_t[name]["d"][w] - without[name]["d"][w]) <= 1e-8 * scale, (name, w)


def test_lockup_behind_a_gear_matches_the_closed_form():
    """A clutch behind a gear: J1 (w0) drives gear g (ratio r = w_a / w_b), whose flange_b
    slips against J2 at rest. Sliding, J2 gains T / J2 and J1 loses T / (r J1), so the lock is
    at t_l = w0 r J1 J2 / (T (J2 + r^2 J1)) and after it w2 = r J1 w0 / (r^2 J1 + J2); their
    derivatives w.r.t. r, forward and adjoint. The slip speed w2 - w1 / r has the ratio in its
    coefficients, so it stays a difference of states (sensitivity.maps.slip_coordinates)."""
    from gearlib.sensitivity.maps import slip_coordinates
    from gearlib import Model
    from gearlib.components.blocks import Constant
    from gearlib.components.friction import BACKWARD, STUCK, Clutch
    from gearlib.components.rotational import IdealGear, Inertia
    from gearlib.sensitivity import event_time

    J1, J2, w0, r, T = 1.0, 2.0, 10.0, 0.5, 5.0
    m = Model("geared")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=w0)
    m.g = IdealGear(ratio=r)
    m.c = Clutch(mu_k=0.5, cgeo=1.0, fn_max=T / 0.5)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=0.0)
    m.f = Constant(k=1.0)
    m.connect(m.J1.flange_b, m.g.flange_a)
    m.connect(m.g.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    sim = gearlib.Simulator(m, rtol=1e-11, atol=1e-13)
    res = sim.run(3.0, tape=True)
    assert slip_coordinates(sim.modes.dae((BACKWARD,))) is None
    t_l = w0 * r * J1 * J2 / (T * (J2 + r ** 2 * J1))
    dt_l = (w0 * J1 * J2 / T) * (J2 - r ** 2 * J1) / (J2 + r ** 2 * J1) ** 2
    dw = J1 * w0 * (J2 - r ** 2 * J1) / (r ** 2 * J1 + J2) ** 2
    outs = [event_time("c", STUCK), at("J2.w", 2.5)]
    for mode in ("forward", "adjoint"):
        out = Sensitivity(sim, res, outs, ["g.ratio"]).run(mode)
        lock = out[outs[0].name]
        assert lock["value"] == pytest.approx(t_l, rel=1e-9)
        assert lock["d"]["g.ratio"] == pytest.approx(dt_l, rel=1e-8), mode
        assert out["J2.w@2.5"]["d"]["g.ratio"] == pytest.approx(dw, rel=1e-8), mode


@pytest.mark.parametrize("w", list(CC_PARAMS))
def test_coupled_clutches_sensitivities_against_central_differences(cc_derivatives, w):
    """Outputs read after several locks and unlocks (clutch1 locks at 0.79 and 0.91 s, breaks
    away at 0.83 and 1.00 s): central differences of full re-simulations, h = 1e-4 relative."""
    fwd, _ = cc_derivatives
    h = 1e-4 * abs(CC_PARAMS[w])
    vals = []
    for sign in (1, -1):
        p = {w: CC_PARAMS[w] + sign * h}
        sim, res = _cc(p)
        vals.append(Sensitivity(sim, res, CC_OUTPUTS, [w]).run("forward"))
    for fi in CC_OUTPUTS:
        fd = (vals[0][fi.name]["value"] - vals[1][fi.name]["value"]) / (2 * h)
        d = fwd[fi.name]["d"][w]
        scale = max(abs(v) for v in fwd[fi.name]["d"].values())
        # relative error < 1e-4, with a floor of 1e-7 of the output's largest derivative for
        # derivatives that (nearly) vanish, where the relative error of the differences is noise
        assert abs(d - fd) <= 1e-4 * abs(fd) + 1e-7 * scale, (fi.name, w, d, fd)


def test_signal_read_at_the_end_of_an_integral_window():
    """A signal read at the time an integral window ends (the last time any output reads) is
    the run's value there, with the derivative it has alone (it read 0 before)."""
    sim, res = _cc()
    both = Sensitivity(sim, res, [at("J4.w", 1.2), integral("J1.w", 0.0, 1.2)], ["J3.J"]).run("forward")
    alone = Sensitivity(sim, res, [at("J4.w", 1.2)], ["J3.J"]).run("forward")
    v = both["J4.w@1.2"]
    assert v["value"] == pytest.approx(np.interp(1.2, res.time, res["J4.w"]), rel=1e-7)
    assert v["value"] == pytest.approx(alone["J4.w@1.2"]["value"], rel=1e-9)
    assert v["d"]["J3.J"] == pytest.approx(alone["J4.w@1.2"]["d"]["J3.J"], rel=1e-7)
    assert abs(v["d"]["J3.J"]) > 1e-3


def test_breakpoint_time_derivative():
    """Moving the engagement step of clutch2 moves the time J3 reaches a speed one to one."""
    sim, res = _cc()
    r = Sensitivity(sim, res, [crossing("J3.w", 2.0, 0.4, 1.0)], ["step1.start_time"]).run("forward")
    assert r[next(iter(r))]["d"]["step1.start_time"] == pytest.approx(1.0, rel=1e-9)


def test_output_spec_parsing():
    assert parse("output_speed_rpm@6.0") == at("output_speed_rpm", 6.0, label="output_speed_rpm@6.0")
    f = parse("int:clutch_power_W@0:8")
    assert (f.kind, f.signal, f.a, f.b) == ("integral", "clutch_power_W", 0.0, 8.0)
    f = parse("crosslast:output_speed_rpm@3:8=200")
    assert (f.kind, f.which, f.level) == ("crossing", "last", 200.0)
    with pytest.raises(GearlibError, match="expected NAME@TIME"):
        parse("output_speed_rpm")
    with pytest.raises(GearlibError, match="cannot parse"):
        parse("max:x@1")


def test_bad_sensitivity_requests():
    sim, res = _lockup()
    with pytest.raises(GearlibError, match=r"--wrt 'c\.mu': not a free parameter.*c\.mu_k"):
        Sensitivity(sim, res, [at("J2.w", 1.0)], ["c.mu"])
    with pytest.raises(GearlibError, match=r"unknown signal 'J2\.ww'"):
        Sensitivity(sim, res, [at("J2.ww", 1.0)], ["c.mu_k"]).run()
    with pytest.raises(GearlibError, match="does not cross"):
        Sensitivity(sim, res, [crossing("J2.w", 50.0, 0.0, 3.0)], ["c.mu_k"])
    plain = sim.run(1.0)
    with pytest.raises(GearlibError, match="tape=True"):
        Sensitivity(sim, plain, [at("J2.w", 0.5)], ["c.mu_k"])


def test_chariot_sensitivities_before_the_first_unlock(tmp_path):
    """Through the engagement of the high clutch (an event) and the ramp breakpoints, with the
    steady start moving with the parameters: forward vs adjoint and vs central differences.

    The engagement is flat (the clutch force rises as t^4 through its threshold, dg/dt =
    -1.5e-8 of the nominal per s): the simulator locates it up to 8 us past the crossing. The
    sweeps continue from their own transitions at their own crossings (gearlib.sensitivity.
    sweep); when they restarted from the recorded state at the recorded time instead,
    forward and adjoint agreed to 1e-9 but were both 5.8e-6 (current, t_shift) and 9.5e-6
    (speed, t_shift) off the differences. Measured now: within 3.1e-7 of the differences
    (h = 1e-4; 4e-8 against differences at rtol 1e-11), and within 4.3e-9 of each other; with
    the tolerances one ulp larger (GEARLIB_ROUNDOFF=up) within 1.9e-8: the two sweeps' own
    integration errors at rtol 1e-10, which change with the last bits. Their bound, 2e-7, is 10x
    that spread and 10x below the bound against the differences.

    The differences use steps of 3e-4: their truncation error there is ~1.5e-7 (measured from
    steps of 1e-3 and 3e-3: 4e-6 and 1.5e-5, growing as h^2) and the re-simulations' error
    divided by the step ~rtol / 3e-4 = 3e-7 of the derivative; the bound, 2e-6, is that with a
    margin of 4."""
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    def sim():
        return gearlib.Simulator(build(), rtol=1e-10, atol=1e-12)

    outs = ["motor_current_A@3.5", "output_speed_rpm@3.9"]
    wrt = ["h_eff", "t_shift", "J_L"]
    fwd, res = scenarios.sensitivity("upshift", sim(), outs, wrt)
    adj, _ = scenarios.sensitivity("upshift", sim(), outs, wrt, mode="adjoint")
    assert res.events[0].component == "clutch_high" and res.events[0].time < 3.5
    for o in outs:
        for w in wrt:
            assert adj[o]["d"][w] == pytest.approx(fwd[o]["d"][w], rel=2e-7)
    p0 = {"h_eff": res.parameters["h_eff"], "t_shift": 3.0}
    for w, p in p0.items():
        h = 3e-4 * p
        v = [scenarios.sensitivity("upshift", sim(), outs, [w], {w: p + sg * h})[0] for sg in (1, -1)]
        for o in outs:
            fd = (v[0][o]["value"] - v[1][o]["value"]) / (2 * h)
            assert fwd[o]["d"][w] == pytest.approx(fd, rel=2e-6), (o, w)


def test_sensitivity_cli_writes_the_json(tmp_path):
    import json
    from gearlib.cli import main
    out = tmp_path / "s.json"
    rc = main(["sensitivity", "coupled_clutches", "--of", "J4.w@1.4", "--of", "max:J3.w@0.9:1.5",
               "--wrt", "clutch1.peak,J3.J", "--json", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    d = doc["of"]["J4.w@1.4"]["d"]
    assert set(d) == {"clutch1.peak", "J3.J"} and d["J3.J"] < 0
    assert main(["sensitivity", "coupled_clutches", "--of", "J4.w@1.4", "--wrt", "nope"]) == 2


def _downshift_differences(res, outputs, wrt, h_rel=1e-4):
    """Central differences of downshift outputs from full re-simulations at rtol 1e-10, each
    with the switching sequence of ``res``."""
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    sim = gearlib.Simulator(build(), rtol=1e-10, atol=1e-12)
    fd = {o: {} for o in outputs}
    for w in wrt:
        p, v = res.parameters[w], []
        h = h_rel * abs(p)
        for sign in (1, -1):
            r, run = scenarios.sensitivity("downshift", sim, outputs, [w], sets={w: p + sign * h},
                                           mode="values")
            assert [e.component for e in run.events] == [e.component for e in res.events]
            v.append(r)
        for o in outputs:
            fd[o][w] = (v[0][o]["value"] - v[1][o]["value"]) / (2 * h)
    return fd


CHATTER = ["output_speed_rpm@6.0", "int:clutch_power_W@3:6"]


@functools.lru_cache(maxsize=None)
def _chatter_differences(out, steps=(1e-3, 3e-3)):
    """d out/d mu_s through the downshift's chatter by central differences of re-simulations at
    rtol 1e-10, at relative steps ``steps``: (their mean, their spread), once per process for
    the tests that compare with them. Below 3e-4 the re-simulations' error, divided by the
    step, dominates (see
    test_chariot_downshift_derivatives_at_tight_tolerance_are_right_or_flagged)."""
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    base = scenarios.run("downshift", gearlib.Simulator(build(), rtol=1e-10, atol=1e-12))
    fd = [_downshift_differences(base, [out], ["mu_s"], h_rel=h)[out]["mu_s"] for h in steps]
    return float(np.mean(fd)), float(np.ptp(fd))


def test_tangents_of_small_inertias_through_the_steady_phase():
    """At the sensitivity CLI's rtol 1e-10, through the downshift's 3 s steady phase: the
    tangents w.r.t. the clutch drums' inertias and the shaft damping are round-off there, and
    held to the states' atol they made IDAS resolve the shaft oscillations of that round-off
    (IDA_TOO_MUCH_WORK). Held to atol / |p| they complete. At 3.3 s, through the low clutch's
    engagement (no Stribeck transient yet), they agree with the adjoint (measured: 4e-7, 6e-8
    and 5e-5, the adjoint converging to forward mode's value at rtol 1e-12; bound: the
    adjoint's check tolerance, in relative parameter changes) and, for the
    inertias, with central differences (measured within 2e-4 at h = 1e-3; at smaller steps the
    differences are noise: 1.98366 and 1.98547 at 1e-4 and 1e-5 against 1.98312 for J_cd1;
    xi_s = 1e-5 moves the speed by 3e-6 rpm, too little for differences of runs at 1e-10)."""
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    outs, wrt = ["output_speed_rpm@3.3"], ["J_cd1", "J_cf2", "xi_s"]
    sim = gearlib.Simulator(build(), rtol=1e-10, atol=1e-12)
    fwd, res = scenarios.sensitivity("downshift", sim, outs, wrt)
    adj, _ = scenarios.sensitivity("downshift", sim, outs, wrt, mode="adjoint", fallback=False)
    fd = _downshift_differences(res, outs, wrt[:2], h_rel=1e-3)
    # in relative parameter changes (p dy/dp), within the adjoint's own check tolerance of the
    # largest: xi_s moves the speed by 1e-6 of what the inertias do
    p = np.array([res.parameters[w] for w in wrt])
    f = p * np.array([fwd[outs[0]]["d"][w] for w in wrt])
    a = p * np.array([adj[outs[0]]["d"][w] for w in wrt])
    assert np.max(np.abs(a - f)) <= ADJOINT_CHECK_TOL * np.max(np.abs(f)), (a, f)
    for w in wrt[:2]:
        d = fwd[outs[0]]["d"][w]
        assert adj[outs[0]]["d"][w] == pytest.approx(d, rel=ADJOINT_CHECK_TOL), w
        assert fd[outs[0]][w] == pytest.approx(d, rel=1e-3), w


def test_chariot_downshift_derivatives_through_the_chatter():
    """Through the downshift's stick-slip chatter (clutch_high switches 56 times in 0.22 s): each
    Stribeck breakaway and lock-up is a transient with growth rates of 1e5-1e7 /s, so a segment
    re-integrated for its tangents parts from the recorded one; the tangents are only right when
    the event is located on the re-integrated trajectory itself (gearlib.sensitivity.locate.to_event: before,
    d speed/d mu_s was 8 % off, and -41 instead of 0.70 with the integral in the same sweep).

    The 2 % bound is what the differences support here: the slip onsets of the chatter are
    ill-conditioned, and two difference quotients of the same quantity (read from the dense
    output or from the segment flows) differ by 0.1-0.3 %. Measured at rtol 1e-7, with the slip
    speeds as integration coordinates: 0.57-0.64 % (mu_s; 1.5 % with the speed requested
    alone) and 0.04-0.5 % (h_eff); before them 0.8-1.0 % and 0.06-0.35 %."""
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    wrt = ["mu_s", "h_eff"]
    sim = gearlib.Simulator(build(), rtol=1e-7, atol=1e-9)  # gearlib run's (the sensitivity CLI: 1e-10)
    r, res = scenarios.sensitivity("downshift", sim, CHATTER, wrt)
    assert sum(e.component == "clutch_high" for e in res.events) > 50
    fd = _downshift_differences(res, CHATTER, wrt)
    for o in CHATTER:
        for w in wrt:
            assert r[o]["d"][w] == pytest.approx(fd[o][w], rel=0.02), (o, w)
    # the speed requested alone: other pieces (no integral window edges), other re-integrated
    # slip onsets, the same bound (with the integral in the sweep it was -41 against 0.70
    # before the events were located on the re-integrated trajectories)
    alone, _ = scenarios.sensitivity("downshift", sim, CHATTER[:1], wrt)
    for w in wrt:
        assert alone[CHATTER[0]]["d"][w] == pytest.approx(fd[CHATTER[0]][w], rel=0.02), w


def test_chariot_downshift_derivatives_at_tight_tolerance_are_right_or_flagged():
    """At the sensitivity CLI's rtol 1e-10, d speed(8 s)/d mu_s through the downshift's chatter,
    with mu_s alone and together with the benchmark's 20 parameters, against central
    differences: each is within 3e-3 of them, or forward mode's step check has warned that its
    tangents through a breakaway depend on the integrator's steps; a flagged sweep, run again
    at rtol 1e-9 as the warning advises (compare another rtol), is within 3e-3 and silent.

    3e-3: the derivatives' spread under perturbations of the last bits (see
    test_chariot_downshift_forward_through_the_first_breakaway). The first breakaway (3.338 s)
    starts slowly (slip jerk 1.7e5 rad/s^3, against 6e6-2e7 at the later ones) and then escapes
    through growth rates up to 1.8e7 /s. Measured on 2026-12-22: 0.15300 (mu_s alone) and
    0.15270 (20 parameters), both silent; differences 0.15306.

    The differences use steps of 1e-3 of mu_s: steps of 1e-5, 1e-4, 3e-4 and 1e-3 gave
    0.15858, 0.15237, 0.15296 and 0.15288 (on the machine of 2026-12-19): below 3e-4 the
    re-simulations' integration error through the chatter, divided by the step, dominates."""
    import warnings
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    out = "output_speed_rpm@8.0"

    def sweep(rtol, wrt):
        sim = gearlib.Simulator(build(), rtol=rtol, atol=rtol * 1e-2)
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            r, res = scenarios.sensitivity("downshift", sim, [out], wrt)
        steps = any("depend on the integrator's steps" in str(w.message) for w in rec)
        return r[out]["d"]["mu_s"], steps, res

    got = {}
    for wrt in (["mu_s"], WRT20):
        got[len(wrt)] = sweep(1e-10, wrt)
    res = got[1][2]
    fd = _downshift_differences(res, [out], ["mu_s"], h_rel=1e-3)[out]["mu_s"]
    for n, (d, flagged, _) in got.items():
        if flagged:
            d, flagged, _ = sweep(1e-9, ["mu_s"] if n == 1 else WRT20)
            assert not flagged, n
        assert d == pytest.approx(fd, rel=3e-3), (n, d, fd)


def _scaled(res, d, outs, wrt):
    """Derivatives in relative parameter changes, ``p dy/dp``, per output."""
    p = np.array([res.parameters[w] for w in wrt])
    return {o: p * np.array([d[o]["d"][w] for w in wrt]) for o in outs}


def test_chariot_upshift_adjoint_through_the_breakaway():
    """Through the upshift's Stribeck breakaway of the low clutch at 4.0 s (a grazing start:
    zero slip, zero slip acceleration) and the high clutch's lock at 5.45 s, at the sensitivity
    CLI's rtol 1e-10, the adjoint against forward mode. The breakaway's transition and the first
    piece after it are transposed together, and so is the last piece before the lock (their
    Jacobians computed forward, ``gearlib.sensitivity.composite``), unless their checks send
    the adjoint to forward tangents through that stretch.

    Compared in relative parameter changes, ``p dy/dp``: at 8 s, ``mu_s`` moves the speed by
    1e-3 of what ``h_eff`` does. Measured on 2026-12-22 with rtol and atol as given and one ulp
    above and below (the last bits of the arithmetic): 5e-9 to 2.8e-7 of the largest component,
    1.4e-6 to 1.7e-5 relative for ``mu_s``. The bounds, 3e-6 and 2e-4, leave a margin of 10
    and still catch the adjoint's own backward solve of the breakaway's piece (9e-6 and
    2.1e-3)."""
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    outs, wrt = ["output_speed_rpm@8.0", "output_speed_rpm@4.5"], ["mu_s", "mu_k", "kp", "h_eff"]
    sim = gearlib.Simulator(build(), rtol=1e-10, atol=1e-12)
    sens, res = scenarios.sensitivity_analysis("upshift", sim, outs, wrt)
    f = _scaled(res, sens.run("forward"), outs, wrt)
    a = _scaled(res, sens.run("adjoint"), outs, wrt)
    assert any(e.component == "clutch_low" and e.from_mode == 0 for e in res.events)
    assert sens.mode_used == "adjoint"
    assert sens.composite_stats["joint"] == 2 or sens.forward_until is not None
    i = wrt.index("mu_s")
    for o in outs:
        assert np.max(np.abs(a[o] - f[o])) <= 3e-6 * np.max(np.abs(f[o])), o
        assert abs(a[o][i] - f[o][i]) <= 2e-4 * abs(f[o][i]), o


def test_chariot_upshift_adjoint_gradient_of_twenty_parameters():
    """The benchmark's 20-parameter gradient of the upshift's speed at 8 s (41 composite columns
    in one solve, at the breakaway and at the lock), against forward mode, in relative
    parameter changes. The state columns are scaled by ``1 / max(|dte|, 1 s)``
    (``gearlib.sensitivity.composite``). Measured on 2026-12-22: 5.4e-7 of the largest
    component, where forward mode moves by 6.7e-8 between rtol 1e-10 and 1e-9 (the 41 columns'
    joint solve is the adjoint's error). The bound, 1e-5, leaves a margin of 18 and still
    catches the errors of the composites' other scalings (columns scaled by the states'
    sizes: 1.4e-5; the breakaway's piece by the backward solve: 4.7e-5)."""
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    wrt = WRT20
    out = "output_speed_rpm@8.0"
    sim = gearlib.Simulator(build(), rtol=1e-10, atol=1e-12)
    sens, res = scenarios.sensitivity_analysis("upshift", sim, [out], wrt)
    f = _scaled(res, sens.run("forward"), [out], wrt)[out]
    a = _scaled(res, sens.run("adjoint"), [out], wrt)[out]
    assert sens.mode_used == "adjoint"
    assert np.max(np.abs(a - f)) <= 1e-5 * np.max(np.abs(f))


def test_adjoint_through_chatter_falls_back_to_forward_mode():
    """The adjoint through the downshift's 28 slip phases warns and computes the derivatives in
    forward mode (the same numbers); asked not to, it warns that there the adjoint costs as
    much and is less accurate at loose tolerances.
    Through the CoupledClutches' locks and unlocks (no unstable transient) it does not warn."""
    import warnings
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    sim = gearlib.Simulator(build(), rtol=1e-7, atol=1e-9)
    S, res = scenarios.sensitivity_analysis("downshift", sim, CHATTER[:1], ["mu_s"])
    with pytest.warns(UserWarning, match=r"through 28 segments with fast unstable transients.*"
                                         r"computed in forward mode instead"):
        adj = S.run("adjoint")
    assert S.mode_used == "forward"
    fwd = S.run("forward")
    assert S.mode_used == "forward"
    assert adj[CHATTER[0]]["d"]["mu_s"] == pytest.approx(fwd[CHATTER[0]]["d"]["mu_s"], rel=1e-12)
    with pytest.warns(UserWarning, match=r"through 28 segments.*costs as much as forward mode"):
        assert not S._warn_adjoint(fallback=False)
    sim, res = _cc()
    cc = Sensitivity(sim, res, CC_OUTPUTS[:1], ["J3.J"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cc.run("adjoint")
    assert cc.mode_used == "adjoint"


def test_chariot_downshift_forward_through_the_first_breakaway():
    """The first breakaway of the chatter (3.338 s: a slow start from zero slip, then an escape
    within 16.5 us through growth rates up to 1.8e7 /s), at rtol 1e-9 with mu_s and h_eff, and
    atol 1e-9 * 1e-2 and 1e-11 (one ulp apart: arithmetic that differs in its last bits).
    Every first piece of the chatter's 28 slip phases is step-checked (agreed, or replaced by
    two integrations that agree), none twinned and no warning. (Without the check, with atol
    one ulp above 1e-11, the derivative was 0.70858, 1 % off: an inaccurate integration of one
    escape.) Both are within 3e-3 of central
    differences and of each other: forward mode's own spread under such perturbations (atol,
    rtol or mu_s one ulp apart: 0.70123-0.70297 on 2026-12-22) with the differences' (steps of
    1e-3 and 3e-3: 1.4e-4 apart). Measured on 2026-12-22: 0.70125, 0.70173; differences
    0.70149."""
    import warnings
    from gearlib.components.friction import STUCK
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    got = []
    for atol in (1e-9 * 1e-2, 1e-11):
        sim = gearlib.Simulator(build(), rtol=1e-9, atol=atol)
        S, res = scenarios.sensitivity_analysis("downshift", sim, CHATTER, ["mu_s", "h_eff"])
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            got.append(S.run("forward")[CHATTER[0]]["d"]["mu_s"])
        slips = sum(e.component == "clutch_high" and e.from_mode == STUCK and e.time < 6.0
                    for e in res.events)
        checks = S.step_checks
        assert checks["agreed"] + checks["replaced"] == slips and checks["twinned"] == 0, checks
    fd, spread = _chatter_differences(CHATTER[0])
    assert spread <= 1e-3 * abs(fd), (fd, spread)
    for d in got:
        assert d == pytest.approx(fd, rel=3e-3), (got, fd)
    assert got[0] == pytest.approx(got[1], rel=3e-3)


# ---- the sweeps' checks, reached through the integrations they check ----------------------------
def _inject(monkeypatch, rule):
    """Fault injection at the integrator, with the checks' thresholds left as they are: each
    ``ModeMaps.tangent_flow`` call is given to ``rule(mp, fine, t0, H, max_steps, tol_factor)``,
    which returns a factor for its tangents (an inaccurate integration of a Stribeck escape, as
    IDAS once gave the downshift's first breakaway: 8 %, see ``gearlib.sensitivity.checks``), an
    exception to raise (IDAS running out of steps), or None (the call is left alone)."""
    from gearlib.sensitivity.maps import ModeMaps
    orig = ModeMaps.tangent_flow

    def flow(mp, fine, X0, P, dX0, dP, pbar=None, max_steps=None, tol_factor=1.0):
        what = rule(mp, fine, float(P[mp.nc]), float(P[mp.nc + 1]), max_steps, tol_factor)
        if isinstance(what, Exception):
            raise what
        xe, A = orig(mp, fine, X0, P, dX0, dP, pbar, max_steps, tol_factor)
        return (xe, A) if what is None else (xe, A * what)

    monkeypatch.setattr(ModeMaps, "tangent_flow", flow)


def _first_piece(t_event, factors):
    """A rule for :func:`_inject`: the fine piece that starts at ``t_event``, its tangents scaled
    by ``factors[tol_factor]`` (1: the sweep's own integration; 0.1, 10, 0.3: the checks')."""
    def rule(mp, fine, t0, H, max_steps, tol_factor):
        if fine and H > 0 and abs(t0 - t_event) <= 1e-6:  # (the next piece: 16 us later)
            return factors.get(tol_factor)
        return None
    return rule


def _downshift_at(rtol, outputs, wrt):
    """The downshift's Sensitivity at ``rtol`` and the time of clutch_high's first breakaway."""
    from gearlib.components.friction import STUCK
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios

    sim = gearlib.Simulator(build(), rtol=rtol, atol=rtol * 1e-2)
    S, res = scenarios.sensitivity_analysis("downshift", sim, outputs, wrt)
    t_b = next(e.time for e in res.events if e.component == "clutch_high" and e.from_mode == STUCK)
    return S, res, t_b


def test_step_check_replaces_an_integration_that_two_others_contradict(monkeypatch):
    """The step check integrates the first piece after each breakaway again with other steps
    (``gearlib.sensitivity.checks.consensus``: at 0.1, 10 and 0.3 times the tolerances, as far as needed);
    where two of those agree with each other and the sweep's own integration does not, theirs
    replace it (state and tangents). Here the sweep's own integration of the downshift's first
    breakaway (3.338 s) carries the 8 % tangent error that IDAS once gave it: unchecked, the
    derivative moves by that error's effect; checked, the piece is replaced and the derivative
    is the clean run's, to the replacement's own difference (its tangents within
    STEP_CHECK_TOL of the clean ones, against the glitch's 8 %). Measured on 2026-12-22: clean
    0.701371, unchecked 0.751826, checked 0.701347."""
    import gearlib.sensitivity as gs

    out = CHATTER[0]
    S, _, t_b = _downshift_at(1e-7, [out], ["mu_s"])
    clean = S.run("forward")[out]["d"]["mu_s"]
    assert S.step_checks["replaced"] == 0 and S.step_checks["agreed"] == 28
    _inject(monkeypatch, _first_piece(t_b, {1.0: 1.08}))
    off = S.run("forward", check_steps=False)[out]["d"]["mu_s"]
    fixed = S.run("forward")[out]["d"]["mu_s"]
    assert S.step_checks["replaced"] == 1 and S.step_checks["agreed"] == 27
    assert abs(fixed - clean) <= gs.STEP_CHECK_TOL / 0.08 * abs(off - clean), (clean, off, fixed)
    assert abs(off - clean) > 1e-3 * abs(clean)  # the glitch matters


def test_step_check_carries_both_tangent_sets_and_warns_where_no_two_integrations_agree(monkeypatch):
    """Where no two integrations of the first piece after a breakaway agree (each off by another
    factor here, 5-30 % apart), the sweep carries its own tangents and those of the first
    other integration on to the outputs; derivatives that differ there by more than TWIN_TOL
    are a warning with both values, and the first (the run's own, returned) is the unchecked
    run's up to the difference the twin's wider integration makes (its steps also follow the
    second set), a small part of the two sets' difference. Measured on 2026-12-22: unchecked
    0.751826, returned 0.751883, the second set 0.669855."""
    import gearlib.sensitivity as gs

    out = CHATTER[0]
    S, _, t_b = _downshift_at(1e-7, [out], ["mu_s"])
    factors = {1.0: 1.08, 0.1: 0.95, 10.0: 1.2, 0.3: 0.9}
    _inject(monkeypatch, _first_piece(t_b, factors))
    own = S.run("forward", check_steps=False)[out]["d"]["mu_s"]
    with pytest.warns(UserWarning, match=r"after the event at t = 3\.338\d* s .*depend on the "
                                         r"integrator's steps: d output_speed_rpm@6\.0/d mu_s") as rec:
        d = S.run("forward")[out]["d"]["mu_s"]
    assert S.step_checks["twinned"] == 1
    msg = next(str(w.message) for w in rec if "integrator's steps" in str(w.message))
    first, second = (float(v) for v in re.search(r"/d mu_s is (\S+), and (\S+) with", msg).groups())
    assert d == pytest.approx(first, rel=1e-5)  # the message's 6 digits
    assert abs(second - first) > gs.TWIN_TOL * abs(first)
    assert abs(d - own) <= 0.1 * abs(second - first), (own, d, second)


@pytest.mark.filterwarnings("ignore:adjoint sensitivities through")
def test_chariot_downshift_adjoint_through_the_chatter():
    """At rtol 1e-7 the adjoint (``fallback=False``) through the downshift's 56 switches, with
    the first piece of each breakaway and the last piece before each lock-up transposed from
    forward Jacobians (56 composite pieces, solved jointly, but for those whose check gives them
    up: 0 or 2 in the runs measured). Its own check against forward
    mode (``Sensitivity._verify_adjoint``) passes or has warned; against central differences
    it is within the 2 % that forward mode is held to there (the differences of the chatter's
    ill-conditioned slip onsets: test_chariot_downshift_derivatives_through_the_chatter)."""
    import warnings

    out = CHATTER[0]
    S, res, _ = _downshift_at(1e-7, [out], ["mu_s"])
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        adj = S.run("adjoint", fallback=False)[out]["d"]["mu_s"]
    flagged = any("disagree with forward mode" in str(w.message) for w in rec)
    # 56 composites, jointly solved, except those a check gave up (forward tangents through
    # them, from the start: how many depends on the last bits of the arithmetic)
    assert S.mode_used == "adjoint" and S.composite_stats["joint"] + S.composite_stats["columns"] > 0
    assert S.composite_stats["joint"] + S.composite_stats["columns"] <= 56
    assert flagged or S.adjoint_check["error"] <= 1e-3
    fd = _downshift_differences(res, [out], ["mu_s"], h_rel=1e-3)[out]["mu_s"]
    assert adj == pytest.approx(fd, rel=0.02)


@pytest.mark.filterwarnings("ignore:adjoint sensitivities through")
@pytest.mark.parametrize("atol_ulps", [0, -1])
def test_chariot_downshift_adjoint_through_the_chatter_at_rtol_1e_9_is_right_or_flagged(atol_ulps):
    """At rtol 1e-9, d speed(6 s)/d mu_s by the adjoint (``fallback=False``) through the
    downshift's 28 slip phases, with atol 1e-9 * 1e-2 and one ulp below it (arithmetic that
    differs in its last bits only, as on another machine): within 3e-3 of central differences,
    or the adjoint's own check has warned that it disagrees with forward mode.

    3e-3: forward mode's own spread under such perturbations (atol and rtol one ulp apart, mu_s
    one ulp apart: 0.70123-0.70297, measured on 2026-12-22), and that of differences at steps
    of 1e-3 and 3e-3 (1.4e-4 apart, checked by the test). Measured on 2026-12-22: 0.701964 and
    0.703652 (flagged); the differences 0.70149. Before the adjoint's composite checks took
    the consensus of other integrations, the first case was 0.788568, silently."""
    import warnings

    out = CHATTER[0]
    rtol = 1e-9
    atol = rtol * 1e-2
    for _ in range(-atol_ulps):
        atol = np.nextafter(atol, 0.0)
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios
    sim = gearlib.Simulator(build(), rtol=rtol, atol=atol)
    S, res = scenarios.sensitivity_analysis("downshift", sim, [out], ["mu_s"])
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        adj = S.run("adjoint", fallback=False)[out]["d"]["mu_s"]
    flagged = any("disagree with forward mode" in str(w.message) or "could not be checked"
                  in str(w.message) for w in rec)
    assert S.mode_used == "adjoint"
    fd, spread = _chatter_differences(out)
    assert spread <= 1e-3 * abs(fd), (fd, spread)  # the reference is good to the bound
    assert flagged or adj == pytest.approx(fd, rel=3e-3), (adj, fd)


def _upshift_at(rtol, outs, wrt):
    from gearlib.systems.chariot.model import build
    from gearlib.systems.chariot import scenarios
    sim = gearlib.Simulator(build(), rtol=rtol, atol=rtol * 1e-2)
    return scenarios.sensitivity_analysis("upshift", sim, outs, wrt)


def _first_composite(t_from, what):
    """A rule for :func:`_inject`: the adjoint's composite pieces (integrated within
    COMPOSITE_STEPS) that start after ``t_from``, the first of them only, ``what[tol_factor]``."""
    import gearlib.sensitivity as gs
    first = []

    def rule(mp, fine, t0, H, max_steps, tol_factor):
        if max_steps != gs.COMPOSITE_STEPS or t0 < t_from:
            return None
        if not first:
            first.append(t0)
        return what.get(tol_factor) if t0 == first[0] else None
    return rule


@pytest.mark.parametrize("cause", ["steps", "contradicted", "unchecked"])
def test_adjoint_takes_forward_tangents_through_a_transient_it_cannot_transpose(monkeypatch, cause):
    """The adjoint transposes the first piece after the upshift's breakaway (4.0 s) from a
    forward Jacobian (a composite piece, ``gearlib.sensitivity.composite``). Where it cannot be
    integrated (``steps``: IDAS runs out of steps, jointly and column by column), where the
    check's integrations with other steps agree with each other and not with it
    (``contradicted``: the composite off by 8 %), or where the check cannot be integrated at
    all (``unchecked``), the adjoint restarts with forward tangents from the start through that
    transient, to the high clutch's lock at 5.45 s, and its reverse sweep starts from them. An
    output inside that stretch is forward mode's, one after it the adjoint's; both pass the
    adjoint's check against forward mode (ADJOINT_CHECK_TOL)."""
    import warnings
    import gearlib.sensitivity as gs

    outs, wrt = ["output_speed_rpm@4.5", "output_speed_rpm@8.0"], ["mu_s", "h_eff"]
    sens, res = _upshift_at(1e-8, outs, wrt)
    fwd = sens.run("forward")
    breakaway = next(e.time for e in res.events if e.component == "clutch_low" and e.from_mode == 0)
    fail = RuntimeError('IDASolve returned "IDA_TOO_MUCH_WORK"')
    what = {"steps": {1.0: fail}, "contradicted": {1.0: 1.08},
            "unchecked": {0.1: fail, 10.0: fail, 0.3: fail}}[cause]
    _inject(monkeypatch, _first_composite(breakaway - 1e-6, what))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        adj = sens.run("adjoint")
    lock = next(e.time for e in res.events if e.component == "clutch_high" and e.to_mode == 0)
    assert sens.mode_used == "adjoint" and sens.forward_until == pytest.approx(lock, abs=1e-6)
    assert sens.composite_stats == {"joint": 0, "columns": 0, "forward": 1}
    assert sens.step_checks["moved" if cause == "contradicted" else "unchecked"] == \
        (0 if cause == "steps" else 1)
    assert sens.adjoint_check["error"] <= gs.ADJOINT_CHECK_TOL
    for w in wrt:
        assert adj[outs[0]]["d"][w] == fwd[outs[0]]["d"][w]


@pytest.mark.parametrize("fallback", [True, False])
def test_the_adjoint_is_checked_against_forward_mode(monkeypatch, fallback):
    """The adjoint's derivatives are checked against one forward tangent along a random
    direction (``Sensitivity._verify_adjoint``). An adjoint made wrong by 1 % in one of five
    derivatives (the reverse sweep's result for the first output, through the CoupledClutches'
    locks and unlocks) is caught: a warning naming the output and, with the fallback, forward
    mode's derivatives instead; without it, the adjoint's as computed. The right adjoint passes
    the check far inside its tolerance: forward and adjoint each carry their integration errors
    through six locks and unlocks, measured 7.2e-10 of the gradient's size apart at rtol 1e-12
    (1.06e-9 with the tolerances one ulp larger); the bound, 1e4 rtol, is 10x that and 1e5
    below the check's tolerance."""
    from gearlib.sensitivity import ADJOINT_CHECK_TOL

    sim, res = _cc()
    right = Sensitivity(sim, res, CC_OUTPUTS, list(CC_PARAMS))
    ok = right.run("adjoint")
    assert right.mode_used == "adjoint" and right.adjoint_check["error"] <= 1e4 * sim.rtol
    fwd = Sensitivity(sim, res, CC_OUTPUTS, list(CC_PARAMS)).run("forward")
    import gearlib.sensitivity.reverse as reverse
    orig = reverse.gradient

    def wrong(pb, sweep, k, flow_idx):
        g = orig(pb, sweep, k, flow_idx)
        if k == 0:
            g = g.copy()
            g[1] *= 1.01  # d J4.w@1.45 / d J3.J
        return g

    monkeypatch.setattr(reverse, "gradient", wrong)
    S = Sensitivity(sim, res, CC_OUTPUTS, list(CC_PARAMS))
    what = "computed in forward mode instead" if fallback else r"returned as computed"
    with pytest.warns(UserWarning, match=r"the adjoint's derivatives of J4\.w@1\.45 disagree with "
                                         r"forward mode .*" + what):
        got = S.run("adjoint", fallback=fallback)
    assert S.adjoint_check["error"] > ADJOINT_CHECK_TOL
    assert S.mode_used == ("forward" if fallback else "adjoint")
    d = got["J4.w@1.45"]["d"]["J3.J"]
    if fallback:
        assert d == fwd["J4.w@1.45"]["d"]["J3.J"]
    else:
        assert d == pytest.approx(1.01 * ok["J4.w@1.45"]["d"]["J3.J"], rel=1e-12)


def test_a_sweep_leaves_the_recorded_starts_to_the_next_run():
    """After an event the sweeps continue from their own transition and write its constants
    into their segment; a later run on the same Sensitivity that restarts the segment (the
    values mode restarts every whole segment) must still start from the recorded ones."""
    sim, res = _cc()
    alone = Sensitivity(sim, res, CC_OUTPUTS, ["J3.J"]).run("values")
    sens = Sensitivity(sim, res, CC_OUTPUTS, ["J3.J"])
    sens.run("forward")
    again = sens.run("values")
    assert {k: v["value"] for k, v in again.items()} == {k: v["value"] for k, v in alone.items()}


def test_a_failed_sensitivity_integration_names_segment_mode_and_reason(monkeypatch):
    """An IDAS failure inside a sensitivity sweep is a SimulationError with the segment, the
    mode, IDAS's flag and the number of parameters, not a CasADi stack trace."""
    from gearlib.errors import SimulationError
    from gearlib.sensitivity.maps import ModeMaps

    sim, res = _cc()

    def fail(*args, **kwargs):
        raise RuntimeError('.../idas_interface.cpp:620: IDASolve returned "IDA_TOO_MUCH_WORK".')

    monkeypatch.setattr(ModeMaps, "tangent_flow", fail)
    with pytest.raises(SimulationError, match=r"forward sensitivity integration failed in the "
                       r"segment \[0, [0-9.e-]+\] s, mode \[.*\]: IDAS returned "
                       r"IDA_TOO_MUCH_WORK.*fewer than the 2 parameters") as e:
        Sensitivity(sim, res, CC_OUTPUTS[:1], ["J3.J", "clutch1.peak"]).run("forward")
    assert e.value.time == 0.0

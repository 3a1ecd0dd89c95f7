"""MSL signal blocks: Pulse, Trapezoid, FirstOrder, Division, Abs/Sign/Max/Min/Switch (state
events), CombiTable1Ds/2Ds, and the PID with derivative on error and a time-varying set point.
Closed forms are computed here; tolerances follow from the integrator's rtol."""
import math
from itertools import pairwise

import casadi as ca
import numpy as np
import pytest
from scipy.interpolate import Akima1DInterpolator

import gearlib
from gearlib import Model
from gearlib.components.blocks import (PID, Constant, FirstOrder, Integrator, Pulse, Ramp, Sine,
                                       Step, Trapezoid)
from gearlib.components.math_blocks import Abs, Division, Max, Min, Sign, Switch
from gearlib.components.tables import CombiTable1Ds, CombiTable2Ds
from gearlib.errors import ParameterError, SimulationError
from gearlib.sensitivity import Sensitivity, at

from test_malformed import fails

RTOL = 1e-10
ATOL = 1e-12
TOL = 100 * RTOL  # closed-form comparisons of integrated signals (global error ~ rtol)
EVENT_TOL = 1e-12  # Simulator event_tol: an invariant is zero within EVENT_TOL * nominal


def run(m, t_end, **kw):
    return gearlib.Simulator(m, rtol=RTOL, atol=ATOL, **kw).run(t_end)


def breakpoint_times(res):
    """Times recorded twice (both sides of a breakpoint or an event)."""
    t = res.time
    return t[1:][np.diff(t) == 0]


def after_side(res, name):
    """(time, value) with the value after each breakpoint (drop the 'before' samples)."""
    t, y = res.time, res[name]
    keep = np.ones(len(t), bool)
    keep[:-1] = np.diff(t) != 0
    return t[keep], y[keep]


# ---- sources ----------------------------------------------------------------------------------
PULSE = dict(amplitude=2.0, width=30.0, period=0.4, n_period=3, offset=0.5, start_time=0.1)
TRAP = dict(amplitude=1.5, rising=0.1, width=0.12, falling=0.05, period=0.5, n_period=2,
            offset=-0.2, start_time=0.05)


def pulse_closed_form(t, amplitude, width, period, n_period, offset, start_time):
    k = math.floor((t - start_time) / period)
    if t < start_time or k >= n_period:
        return offset
    return offset + (amplitude if t - start_time - k * period < period * width / 100 else 0.0)


def trapezoid_closed_form(t, amplitude, rising, width, falling, period, n_period, offset,
                          start_time):
    k = math.floor((t - start_time) / period)
    if t < start_time or k >= n_period:
        return offset
    s = t - start_time - k * period
    if s < rising:
        return offset + amplitude * s / rising
    if s < rising + width:
        return offset + amplitude
    if s < rising + width + falling:
        return offset + amplitude * (rising + width + falling - s) / falling
    return offset


def test_pulse_and_trapezoid_values_and_event_times():
    m = Model("m")
    m.p = Pulse(**PULSE)
    m.tr = Trapezoid(**TRAP)
    res = run(m, 1.6, dt=0.01)
    t, yp = after_side(res, "p.y")
    _, yt = after_side(res, "tr.y")
    want_p = [pulse_closed_form(x, **PULSE) for x in t]
    want_t = [trapezoid_closed_form(x, **TRAP) for x in t]
    assert np.max(np.abs(yp - want_p)) <= 1e-12
    assert np.max(np.abs(yt - want_t)) <= 1e-12 * TRAP["amplitude"] / min(
        TRAP["rising"], TRAP["falling"])
    p, tr = PULSE, TRAP
    edges = []
    for k in range(p["n_period"]):
        t0 = p["start_time"] + k * p["period"]
        edges += [t0, t0 + p["period"] * p["width"] / 100]
    for k in range(tr["n_period"]):
        t0 = tr["start_time"] + k * tr["period"]
        edges += [t0, t0 + tr["rising"], t0 + tr["rising"] + tr["width"],
                  t0 + tr["rising"] + tr["width"] + tr["falling"]]
    assert np.allclose(np.sort(breakpoint_times(res)), np.sort(edges), rtol=0, atol=1e-12)


def test_unlimited_trains_repeat_over_any_horizon():
    """n_period = -1 (MSL's default): the trains repeat without end; a run of 40 periods has
    every edge as a breakpoint (from the periodic series, nothing declared per period) and the
    closed-form values; a later start (t_start = 10.05 s) picks up the right period."""
    p = dict(PULSE, n_period=-1)
    tr = dict(TRAP, n_period=-1)
    m = Model("m")
    m.p = Pulse(**p)
    m.tr = Trapezoid(**tr)
    sim = gearlib.Simulator(m, rtol=RTOL, atol=ATOL, dt=0.01)
    for t0, t1 in ((0.0, 16.0), (10.05, 12.0)):
        res = sim.run(t1, t_start=t0)
        t, yp = after_side(res, "p.y")
        _, yt = after_side(res, "tr.y")
        # away from the edges, where the closed form's own floor() is round-off
        away = np.min(np.abs(t[:, None] - np.array(breakpoint_times(res))[None, :]), axis=1) > 1e-9
        big = dict(n_period=10 ** 9)
        want_p = np.array([pulse_closed_form(x, **dict(p, **big)) for x in t])
        want_t = np.array([trapezoid_closed_form(x, **dict(tr, **big)) for x in t])
        assert away.sum() > 0.8 * len(t)  # the edges fall on the grid, the rest is compared
        assert np.max(np.abs(yp - want_p)[away]) <= 1e-12
        assert np.max(np.abs(yt - want_t)[away]) <= 1e-11 * tr["amplitude"] / min(
            tr["rising"], tr["falling"])
    edges = []
    for k in range(int(16.0 / p["period"]) + 1):
        t0 = p["start_time"] + k * p["period"]
        edges += [e for e in (t0, t0 + p["period"] * p["width"] / 100) if e < 16.0]
    got = breakpoint_times(sim.run(16.0))
    assert all(np.min(np.abs(np.array(got) - e)) <= 1e-12 for e in edges)


def test_an_unlimited_pulse_edge_moves_with_the_period():
    """The integral of an unlimited pulse train to a time T inside the pulse k = floor((T -
    t0) / P): int y = a (k w P + T - (t0 + k P)) (k whole pulses, then the current one since its
    rising edge), so d/dP = a (k w - k): every edge of the series moves with n P (forward and
    adjoint; -9.8 here, central differences agree to 1e-9)."""
    from gearlib.sensitivity import Sensitivity, at
    p = dict(PULSE, n_period=-1, offset=0.0)
    m = Model("m")
    m.p = Pulse(**p)
    m.i = Integrator()
    m.connect(m.p.y, m.i.u)
    sim = gearlib.Simulator(m, rtol=RTOL, atol=ATOL)
    T = 3.0
    res = sim.run(T, tape=True)
    a, w, P, t0 = p["amplitude"], p["width"] / 100, p["period"], p["start_time"]
    k = math.floor((T - t0) / P)
    assert T - (t0 + k * P) < w * P  # T is inside pulse k
    assert res.final("i.y") == pytest.approx(a * (k * w * P + T - (t0 + k * P)), rel=1e-9)
    for mode in ("forward", "adjoint"):
        out = Sensitivity(sim, res, [at("i.y", T)], ["p.period"]).run(mode)
        assert out[f"i.y@{T:g}"]["d"]["p.period"] == pytest.approx(a * (k * w - k), rel=1e-9), mode


def test_trapezoid_integral_through_the_kinks_matches_the_area():
    """Integrating the trapezoid: each period adds amplitude (rising/2 + width + falling/2)."""
    m = Model("m")
    m.tr = Trapezoid(**dict(TRAP, offset=0.0))
    m.i = Integrator()
    m.connect(m.tr.y, m.i.u)
    res = run(m, 1.2)
    area = TRAP["amplitude"] * (TRAP["rising"] / 2 + TRAP["width"] + TRAP["falling"] / 2)
    assert res.final("i.y") == pytest.approx(TRAP["n_period"] * area, rel=TOL)


def test_pulse_of_full_width_and_zero_periods():
    m = Model("m")
    m.full = Pulse(amplitude=1.0, width=100.0, period=0.25, n_period=2, start_time=0.1)
    m.none = Pulse(amplitude=1.0, period=0.25, n_period=0, offset=0.3)
    res = run(m, 1.0, dt=0.05)
    t, y = after_side(res, "full.y")
    assert np.array_equal(y, np.where((t >= 0.1) & (t < 0.6), 1.0, 0.0))
    assert np.all(res["none.y"] == 0.3)


# ---- FirstOrder -------------------------------------------------------------------------------
def test_first_order_step_response():
    k, T, h, ts, y0 = 2.5, 0.3, 1.2, 0.2, 0.4
    m = Model("m")
    m.s = Step(height=h, start_time=ts)
    m.f = FirstOrder(k=k, T=T, y_start=y0)
    m.connect(m.s.y, m.f.u)
    res = run(m, 2.0)
    t, y = res.time, res["f.y"]
    want = np.where(t < ts, y0 * np.exp(-t / T),
                    k * h + (y0 * math.exp(-ts / T) - k * h) * np.exp(-(t - ts) / T))
    assert np.max(np.abs(y - want)) <= TOL * k * h


# ---- math blocks ------------------------------------------------------------------------------
A, F, PHASE = 2.0, 1.5, 0.3  # u = A sin(2 pi F t + PHASE)
W = 2 * math.pi * F


def sine_crossings(level, t_end):
    """Times in (0, t_end) where A sin(W t + PHASE) = level."""
    base = math.asin(level / A)
    out = []
    for n in range(-2, int(t_end * F) + 3):
        for ph in (base, math.pi - base):
            t = (ph + 2 * math.pi * n - PHASE) / W
            if 0 < t < t_end:
                out.append(t)
    return sorted(out)


def sine_model():
    m = Model("m")
    m.s = Sine(amplitude=A, f=F, phase=PHASE)
    return m


@pytest.mark.parametrize("block, level, expect", [
    (Abs, 0.0, lambda u, c: np.abs(u)),
    (Sign, 0.0, lambda u, c: np.sign(u)),
    (Max, 0.7, lambda u, c: np.maximum(u, c)),
    (Min, -0.9, lambda u, c: np.minimum(u, c)),
])
def test_kinks_are_state_events_at_the_analytic_crossings(block, level, expect):
    m = sine_model()
    m.b = block()
    if block in (Abs, Sign):
        m.connect(m.s.y, m.b.u)
    else:
        m.c = Constant(k=level)
        m.connect(m.s.y, m.b.u1)
        m.connect(m.c.y, m.b.u2)
    t_end = 2.0
    res = run(m, t_end, event_tol=EVENT_TOL)
    ev = res.event_times("b")
    want = sine_crossings(level, t_end)
    assert len(ev) == len(want)
    assert np.max(np.abs(ev - want)) <= 1e-9
    # exact on both sides: the output follows its mode's equation
    u, y, mode = res["s.y"], res["b.y"], res["b.mode"]
    clear = np.abs(u - level) > 1e-8
    assert np.max(np.abs(y[clear] - expect(u[clear], level))) <= 1e-15 * A
    # the sample just before a switch may lie past the crossing by the event tolerance (the
    # simulator stops where |g| <= EVENT_TOL * nominal; a few times that with the secant steps)
    g = (u - level) if block is not Min else (level - u)
    slack = 4 * EVENT_TOL * 1.0
    assert np.all(g[mode == 1] >= -slack) and np.all(g[mode == -1] <= slack)


def test_switch_jumps_at_the_threshold_crossings():
    thr = 0.5
    m = sine_model()
    m.sw = Switch(threshold=thr)
    m.hi = Constant(k=3.0)
    m.lo = Constant(k=-1.0)
    m.connect(m.hi.y, m.sw.u1)
    m.connect(m.s.y, m.sw.u2)
    m.connect(m.lo.y, m.sw.u3)
    m.i = Integrator()
    m.connect(m.sw.y, m.i.u)
    t_end = 2.0
    res = run(m, t_end, event_tol=EVENT_TOL)
    ev = res.event_times("sw")
    want = sine_crossings(thr, t_end)
    assert len(ev) == len(want) and np.max(np.abs(ev - want)) <= 1e-9
    u, y = res["s.y"], res["sw.y"]
    clear = np.abs(u - thr) > 1e-8
    assert np.array_equal(y[clear], np.where(u[clear] >= thr, 3.0, -1.0))
    # the integral: 3 on the time above the threshold, -1 below
    edges = [0.0] + want + [t_end]
    above = sum(b - a for a, b in pairwise(edges)
                if A * math.sin(W * 0.5 * (a + b) + PHASE) >= thr)
    assert res.final("i.y") == pytest.approx(3.0 * above - (t_end - above), rel=TOL)


def test_abs_integral_matches_the_closed_form():
    m = sine_model()
    m.a = Abs()
    m.i = Integrator()
    m.connect(m.s.y, m.a.u)
    m.connect(m.a.y, m.i.u)
    t_end = 2.0
    res = run(m, t_end)

    def prim(t):  # an antiderivative of A sin(W t + PHASE)
        return -A * math.cos(W * t + PHASE) / W

    edges = [0.0] + sine_crossings(0.0, t_end) + [t_end]
    want = sum(abs(prim(b) - prim(a)) for a, b in pairwise(edges))
    assert res.final("i.y") == pytest.approx(want, rel=TOL)


def test_division():
    m = Model("m")
    m.r = Ramp(height=2.0, duration=1.0, offset=1.0)
    m.c = Constant(k=3.0)
    m.d = Division()
    m.connect(m.c.y, m.d.u1)
    m.connect(m.r.y, m.d.u2)
    res = run(m, 1.0, dt=0.1)
    assert np.max(np.abs(res["d.y"] - 3.0 / (1.0 + 2.0 * res.time))) <= 1e-14 * 3.0


def test_division_by_an_input_that_reaches_zero_stops_with_a_simulation_error():
    m = Model("m")
    m.r = Ramp(height=-2.0, duration=1.0, offset=1.0)  # u2 = 0 at t = 0.5
    m.c = Constant(k=1.0)
    m.d = Division()
    m.i = Integrator()
    m.connect(m.c.y, m.d.u1)
    m.connect(m.r.y, m.d.u2)
    m.connect(m.d.y, m.i.u)
    with pytest.raises(SimulationError):
        run(m, 1.0)


# ---- tables -----------------------------------------------------------------------------------
TAB1 = [[0.0, 1.0, 0.0], [1.0, 3.0, 1.0], [2.0, 2.0, 4.0], [4.0, 2.5, 2.0], [5.0, 0.0, 0.0]]
TAB2 = [[0.0, 0.0, 0.5, 1.0],
        [100.0, 10.0, 20.0, 25.0],
        [200.0, 12.0, 30.0, 45.0],
        [400.0, 5.0, 25.0, 50.0]]


def fn1(tab, col):
    """(value, derivative) functions of a 1-D table's column."""
    u = ca.SX.sym("u")
    e = tab.interpolant(u, col)
    return ca.Function("f", [u], [e, ca.jacobian(e, u)])


def hand_linear(x, y, u):
    """Linear interpolation, extrapolated through the last two points."""
    k = min(max(np.searchsorted(x, u, side="right") - 1, 0), len(x) - 2)
    return y[k] + (y[k + 1] - y[k]) * (u - x[k]) / (x[k + 1] - x[k])


def test_table1d_linear_and_extrapolation_against_hand_interpolation():
    x = np.array([r[0] for r in TAB1])
    probes = [-1.0, 0.0, 0.4, 1.0, 1.5, 3.7, 5.0, 6.5]
    for col in (2, 3):
        y = np.array([r[col - 1] for r in TAB1])
        lin = fn1(CombiTable1Ds(table=TAB1, columns=(2, 3), extrapolation="linear"), col)
        hold = fn1(CombiTable1Ds(table=TAB1, columns=(2, 3)), col)
        for u in probes:
            assert float(lin(u)[0]) == pytest.approx(hand_linear(x, y, u), rel=1e-14, abs=1e-14)
            clamp = min(max(u, x[0]), x[-1])
            assert float(hold(u)[0]) == pytest.approx(hand_linear(x, y, clamp), abs=1e-14)


def test_table1d_smooth_is_akima_and_c1_at_the_knots():
    x = np.array([r[0] for r in TAB1])
    y = np.array([r[1] for r in TAB1])
    f = fn1(CombiTable1Ds(table=TAB1, smoothness="continuous_derivative",
                          extrapolation="linear"), 2)
    ak = Akima1DInterpolator(x, y)
    for u in np.linspace(0, 5, 37):
        assert float(f(u)[0]) == pytest.approx(float(ak(u)), abs=1e-13)
    eps = 1e-12
    for xk in x:  # knots, and the ends into the extrapolation
        lo, hi = f(xk - eps), f(xk + eps)
        assert abs(float(hi[1]) - float(lo[1])) <= 1e-9
        assert abs(float(hi[0]) - float(lo[0])) <= 2 * eps * 10
    # linear extrapolation with the end derivative
    d_end = float(ak(5.0, 1))
    assert float(f(6.0)[0]) == pytest.approx(y[-1] + d_end, abs=1e-12)


def test_table2d_linear_and_smooth():
    u1, u2 = ca.SX.sym("u1"), ca.SX.sym("u2")
    a = np.array(TAB2)
    x1, x2, z = a[1:, 0], a[0, 1:], a[1:, 1:]
    lin = CombiTable2Ds(table=TAB2, extrapolation="linear").interpolant(u1, u2)
    g = ca.Function("g", [u1, u2], [lin])
    for p, q in [(150.0, 0.25), (300.0, 0.9), (100.0, 1.0), (500.0, 0.75), (50.0, -0.5)]:
        i = min(max(np.searchsorted(x1, p, side="right") - 1, 0), len(x1) - 2)
        j = min(max(np.searchsorted(x2, q, side="right") - 1, 0), len(x2) - 2)
        s = (p - x1[i]) / (x1[i + 1] - x1[i])
        t = (q - x2[j]) / (x2[j + 1] - x2[j])
        want = ((1 - s) * (1 - t) * z[i, j] + s * (1 - t) * z[i + 1, j]
                + (1 - s) * t * z[i, j + 1] + s * t * z[i + 1, j + 1])
        assert float(g(p, q)) == pytest.approx(want, rel=1e-14)
    smooth = CombiTable2Ds(table=TAB2, smoothness="continuous_derivative",
                           extrapolation="linear").interpolant(u1, u2)
    h = ca.Function("h", [u1, u2], [smooth, ca.gradient(smooth, ca.vertcat(u1, u2))])
    # on a grid line, the 1-D Akima spline of that line
    for i, p in enumerate(x1):
        ak = Akima1DInterpolator(x2, z[i])
        for q in np.linspace(0, 1, 11):
            assert float(h(p, q)[0]) == pytest.approx(float(ak(q)), abs=1e-12)
    # C1 across the interior grid lines (both gradient components): one-sided gradients
    # eps from the line differ by ~ 2 eps |second derivative| (< 1e-11 here) plus any jump
    for p in x1[1:-1]:
        eps = 1e-13 * p
        for q in (0.1, 0.3, 0.5, 0.8):
            gl, gr = np.array(h(p - eps, q)[1]).ravel(), np.array(h(p + eps, q)[1]).ravel()
            assert np.all(np.abs(gl - gr) <= 1e-9)
    for q in x2[1:-1]:
        eps = 1e-13
        for p in (120.0, 250.0, 390.0):
            gl, gr = np.array(h(p, q - eps)[1]).ravel(), np.array(h(p, q + eps)[1]).ravel()
            assert np.all(np.abs(gl - gr) <= 1e-9)
    # hold: beyond the corner the corner value
    hold = CombiTable2Ds(table=TAB2).interpolant(u1, u2)
    assert float(ca.Function("k", [u1, u2], [hold])(1000.0, 5.0)) == z[-1, -1]


def table_model(smoothness):
    """A ramp through a 1-D table into an integrator."""
    m = Model("m")
    m.r = Ramp(height=4.5, duration=1.0)
    m.tab = CombiTable1Ds(table=TAB1, smoothness=smoothness)
    m.i = Integrator()
    m.connect(m.r.y, m.tab.u)
    m.connect(m.tab.y1, m.i.u)
    return m


@pytest.mark.parametrize("smoothness", ["linear", "continuous_derivative"])
def test_table_in_a_simulation_and_the_sensitivity_through_it(smoothness):
    """i(1) = integral of table(H t) dt over [0, 1] = (1/H) integral of table over [0, H], so
    di/dH = -I / H^2 + table(H) / H with I the integral over [0, H] (exact: the trapezoid rule
    on the linear table, scipy's Akima antiderivative on the smooth one); and against central
    differences of reruns, whose error is the runs' global error (~10 rtol) over h."""
    H = 4.5
    m = table_model(smoothness)
    sim = gearlib.Simulator(m, rtol=RTOL, atol=ATOL)
    res = sim.run(1.0, tape=True)
    out = at("i.y", 1.0)
    d = Sensitivity(sim, res, [out], ["r.height"]).run("forward")[out.name]["d"]["r.height"]
    x = np.array([r[0] for r in TAB1])
    y = np.array([r[1] for r in TAB1])
    if smoothness == "linear":
        xs = np.append(x[x < H], H)
        ys = np.interp(xs, x, y)
        integral, end = np.sum(np.diff(xs) * (ys[1:] + ys[:-1]) / 2), float(np.interp(H, x, y))
    else:
        ak = Akima1DInterpolator(x, y)
        integral, end = float(ak.integrate(0.0, H)), float(ak(H))
    assert res.final("i.y") == pytest.approx(integral / H, rel=TOL)
    assert d == pytest.approx(-integral / H ** 2 + end / H, rel=100 * RTOL)
    h = 1e-4
    up = sim.run(1.0, params={"r.height": H + h}).final("i.y")
    down = sim.run(1.0, params={"r.height": H - h}).final("i.y")
    assert d == pytest.approx((up - down) / (2 * h), abs=10 * RTOL / h)


# ---- PID derivative on error ------------------------------------------------------------------
KP, KI, KD, UM = 1.2, 0.7, 0.2, 0.25


def pid_open_loop(setpoint, Tf, **kw):
    m = Model("m")
    m.sp = setpoint
    m.um = Constant(k=UM)
    m.pid = PID(kp=KP, kI=KI, kd=KD, Tf=Tf, derivative_on="error", **kw)
    m.connect(m.sp.y, m.pid.u_s)
    m.connect(m.um.y, m.pid.u_m)
    return m


@pytest.mark.parametrize("Tf", [0.0, 0.05])
def test_pid_derivative_on_error_with_a_ramp_set_point(Tf):
    H, dur, t0, off = 2.0, 0.5, 0.2, 0.1
    res = run(pid_open_loop(Ramp(height=H, duration=dur, start_time=t0, offset=off), Tf), 1.0)
    a = H / dur
    t, y, D = res.time, res["pid.y"], res["pid.D"]
    t1 = t0 + dur
    if Tf == 0:  # kd du_s/dt piece by piece (the after-side samples at the ramp's corners)
        tc, Dc = after_side(res, "pid.D")
        want_D = np.where((tc >= t0) & (tc < t1), KD * a, 0.0)
    else:  # kd a (1 - exp(-(t - t0)/Tf)) on the ramp, then decaying from its value at t1
        tc, Dc = t, D
        rise = KD * a * (1 - np.exp(-(np.maximum(t, t0) - t0) / Tf))
        at_t1 = KD * a * (1 - math.exp(-dur / Tf))
        want_D = np.where(t < t0, 0.0, np.where(t < t1, rise, at_t1 * np.exp(-(t - t1) / Tf)))
    assert np.max(np.abs(Dc - want_D)) <= TOL * KD * a
    # P and I: e = u_s - u_m, I = kI integral(e) (no limits)
    s = np.clip(t - t0, 0, dur)
    e = off + a * s - UM
    integral = (off - UM) * t + a * np.where(t < t1, s ** 2 / 2, dur ** 2 / 2 + dur * (t - t1))
    want_pi = KP * e + KI * integral
    assert np.max(np.abs((y - D) - want_pi)) <= TOL * (1 + np.max(np.abs(want_pi)))


@pytest.mark.parametrize("Tf", [0.0, 0.04])
def test_pid_derivative_on_error_at_a_set_point_jump(Tf):
    """Tf > 0: the kick D = (kd h / Tf) exp(-(t - ts) / Tf); Tf = 0: the impulse is omitted."""
    h, ts, off = 1.5, 0.3, 0.4
    res = run(pid_open_loop(Step(height=h, start_time=ts, offset=off), Tf), 0.8)
    t, D = after_side(res, "pid.D")
    if Tf == 0:
        assert np.all(D == 0)
    else:
        want = np.where(t < ts, 0.0, (KD * h / Tf) * np.exp(-(t - ts) / Tf))
        assert np.max(np.abs(D - want)) <= TOL * KD * h / Tf
    assert res.at("pid.D", 0.0) == 0.0  # D(0) = 0: the filter starts at the set point


def test_pid_derivative_on_error_equals_measurement_plus_set_point_rate_in_a_loop():
    """In the paper's speed loop with a ramp set point the two forms differ by the filtered
    set-point rate only: y_err - y_meas is not identically zero, and the run completes."""
    from test_control import GAINS, KE, W_SET, speed_loop
    sp = Ramp(height=20.0, duration=0.2, start_time=0.1, offset=W_SET)
    load = Constant(k=0.0)
    res = gearlib.simulate(speed_loop(PID(**GAINS, I_start=KE * W_SET, Tf=0.01,
                                          derivative_on="error"), load, sp), 0.5)
    # D = D_m + kd (filtered ds/dt): the set-point part is the filtered ramp rate
    Ds = res["pid.D"] - res["pid.D_m"]
    a, Tf, kd = 20.0 / 0.2, 0.01, res.parameters["pid.kd"]
    t = res.time
    want = np.where(t < 0.1, 0.0, np.where(t < 0.3, kd * a * (1 - np.exp(-(t - 0.1) / Tf)),
                                           kd * a * (1 - math.exp(-0.2 / Tf))
                                           * np.exp(-(t - 0.3) / Tf)))
    assert np.max(np.abs(Ds - want)) <= 1e-6 * kd * a  # simulate()'s default rtol 1e-8


# ---- malformed --------------------------------------------------------------------------------
def flat(m):
    """Build the simulator (the parameter range checks run when the values are fixed)."""
    return gearlib.Simulator(m)


def test_bad_pulse_and_trapezoid_parameters():
    with fails(ParameterError, r"Pulse", r"n_period = -2", r"-1 \(unlimited\)"):
        Pulse(period=1.0, n_period=-2)
    with fails(ParameterError, r"Pulse", r"n_period = 2\.5", r"integer"):
        Pulse(period=1.0, n_period=2.5)
    m = Model("m")
    m.p = Pulse(period=1.0, width=0.0, n_period=1)
    with fails(ParameterError, r"Pulse 'p'", r"width", r"\(0, 100\]"):
        flat(m)
    m = Model("m")
    m.p = Pulse(period=0.0, n_period=1)
    with fails(ParameterError, r"Pulse 'p'", r"period", r"> 0"):
        flat(m)
    with fails(ParameterError, r"Trapezoid", r"rising \+ width \+ falling = 1\.2 s",
               r"period = 1 s"):
        Trapezoid(rising=0.5, width=0.5, falling=0.2, period=1.0, n_period=1)
    m = Model("m")
    m.t = Trapezoid(rising=-0.1, period=1.0, n_period=1)
    with fails(ParameterError, r"Trapezoid 't'", r"rising", r">= 0"):
        flat(m)


def test_bad_first_order_and_pid_options():
    m = Model("m")
    m.s = Step()
    m.f = FirstOrder(T=0.0)
    m.connect(m.s.y, m.f.u)
    with fails(ParameterError, r"FirstOrder 'f'", r"T", r"> 0"):
        flat(m)
    m = pid_open_loop(Step(), 0.0, us_start=1.0)
    with fails(ParameterError, r"PID 'pid'", r"us_start", r"Tf > 0"):
        flat(m)


@pytest.mark.parametrize("kw, patterns", [
    (dict(table=[[0, 1], [0, 2]]), [r"strictly increasing", r"0 is followed by 0"]),
    (dict(table=[[0, 1], [2, 2], [1, 3]]), [r"strictly increasing", r"2 is followed by 1"]),
    (dict(table=[[0, 1], [1, float("nan")]]), [r"table\[1\]\[1\] = nan", r"not finite"]),
    (dict(table=[[0, 1], [1]]), [r"rectangular"]),
    (dict(table=[[0, 1]]), [r"at least 2 rows", r"shape \(1, 2\)"]),
    (dict(table=[[0, 1], [1, 2]], columns=(3,)), [r"columns = \(3,\)", r"2\.\.2"]),
    (dict(), [r"table is required"]),
    (dict(table=[[0, 1], [1, 2]], smoothness="akima"), [r"smoothness = 'akima'"]),
])
def test_bad_1d_tables(kw, patterns):
    with fails(ParameterError, r"CombiTable1Ds", *patterns):
        CombiTable1Ds(**kw)


def test_bad_2d_tables():
    with fails(ParameterError, r"CombiTable2Ds", r"u2 abscissae", r"strictly increasing"):
        CombiTable2Ds(table=[[0, 1, 1], [0, 1, 2], [1, 3, 4]])
    with fails(ParameterError, r"CombiTable2Ds", r"u1 abscissae", r"strictly increasing"):
        CombiTable2Ds(table=[[0, 1, 2], [1, 1, 2], [0, 3, 4]])
    with fails(ParameterError, r"CombiTable2Ds", r"at least 3 rows"):
        CombiTable2Ds(table=[[0, 1, 2], [1, 1, 2]])
    with fails(ParameterError, r"CombiTable2Ds", r"extrapolation = 'periodic'"):
        CombiTable2Ds(table=TAB2, extrapolation="periodic")


def test_bad_switching_nominal():
    with fails(ParameterError, r"Abs", r"nominal = 0", r"positive"):
        Abs(nominal=0)

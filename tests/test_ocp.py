"""Optimal control on a known mode sequence (gearlib/ocp): a driven inertia locks onto a load
through a clutch whose normal force is the control.

Closed form (docs/tutorials/optimise.md, "A lock with the least heat"): with slip s = w1 - w2,
drive torque T_d on J1 and clutch torque tau = mu fn_max u (0 <= u <= 1) while sliding,
s' = b - a tau with a = 1/J1 + 1/J2, b = T_d/J1, and the heat is
int tau s dt = (b int s dt + s0^2 / 2) / a. With b > 0 it is least where the slip falls fastest:
u = 1 until the lock at t* = s0 / (a mu fn_max - b), heat H* = (b s0 t* / 2 + s0^2 / 2) / a.
After the lock the heat is 0 whatever the force, as long as it holds the clutch stuck:
mu_s fn_max u >= J2 T_d / (J1 + J2)."""
import numpy as np
import pytest

import gearlib
from gearlib import Model
from gearlib.components.blocks import Constant, TimeTable
from gearlib.components.friction import Clutch
from gearlib.components.rotational import ConstantTorque, Inertia
from gearlib.ocp import MultiPhaseProblem
from gearlib.ocp.check import resimulate

J1, J2, W0, TD, MU, FN, PEAK = 1.0, 2.0, 10.0, 2.0, 0.5, 10.0, 1.1
A, B = 1.0 / J1 + 1.0 / J2, TD / J1
T_LOCK = W0 / (A * MU * FN - B)
HEAT = (B * W0 * T_LOCK / 2 + W0 ** 2 / 2) / A
T_END = 5.0


def build(source):
    m = Model("lock")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=W0)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=0.0)
    m.drive = ConstantTorque(tau_constant=TD)
    m.c = Clutch(mu_k=MU, cgeo=1.0, fn_max=FN, peak=PEAK)
    m.f = source
    m.connect(m.drive.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    return m


def problem(u_guess, **kw):
    sim = gearlib.Simulator(build(Constant(k=u_guess)), rtol=1e-10, atol=1e-12)
    guess = sim.run(T_END, tape=True)
    return MultiPhaseProblem(sim, guess, {"f.k": (0.0, 1.0)}, "c.tau*c.w_rel", intervals=10, **kw)


def rebuild(profiles):
    times, values = profiles["f.k"]
    return build(TimeTable(times=list(times), values=list(values)))


@pytest.fixture(scope="module")
def optimum():
    prob = problem(0.6)
    return prob, prob.solve()


def test_the_least_heat_lock_is_found_to_its_closed_form(optimum):
    prob, r = optimum
    assert r.success and r.status == "Solve_Succeeded"
    assert r.phase_modes == ["[c=backward]", "[c=stuck]"]
    assert r.objective == pytest.approx(HEAT, rel=1e-6)
    assert r.phase_ends[0] == pytest.approx(T_LOCK, rel=1e-6) and r.phase_ends[1] == T_END
    times, u = map(np.array, r.profiles["f.k"])
    sliding = times < r.phase_ends[0] - 1e-9
    np.testing.assert_allclose(u[sliding], 1.0, atol=1e-6)
    # stuck: enough force to hold the torque the lock carries (the stiction path constraint)
    hold = J2 * TD / (J1 + J2) / (PEAK * MU * FN)
    assert np.all(u[~sliding] >= hold - 1e-6)


def test_the_hybrid_engine_reproduces_the_optimum(optimum):
    prob, r = optimum
    chk = resimulate(prob, r, rebuild, T_END, rtol=1e-10, atol=1e-12)
    assert chk.same_modes and chk.objective_error < 1e-6
    assert chk.max_phase_end_error < 1e-6


def test_another_start_converges_to_the_same_optimum(optimum):
    r = problem(0.8).solve()  # locks at 2.5 s instead of 4 s
    assert r.success and r.objective == pytest.approx(optimum[1].objective, rel=1e-8)
    assert r.phase_ends[0] == pytest.approx(T_LOCK, rel=1e-6)


def test_a_deadline_before_the_fastest_lock_is_infeasible():
    r = problem(0.6, deadlines={0: 0.9 * T_LOCK}).solve()
    assert not r.success and "Infeasible" in r.status


def test_the_chariot_with_its_clutch_voltages_as_controls_is_the_same_gearbox():
    """model.build(schedule="controls"): each coil voltage from a Constant block (the controls
    of gearlib.ocp) at the upshift's start values; up to the ramp at 3 s it is the paper's
    model to integration accuracy."""
    from gearlib.systems.chariot import SIM_OPTIONS, model, scenarios
    paper = scenarios.run("upshift", gearlib.Simulator(model.build(), **SIM_OPTIONS), t_end=2.0)
    sim = gearlib.Simulator(model.build(schedule="controls"), **SIM_OPTIONS)
    assert {"v_low.k", "v_high.k"} <= set(sim.flat.param_index)
    ctrl = scenarios.run("upshift", sim, t_end=2.0)
    for name in ("load.w", "motor1.inductor.i", "clutch_low.tau", "coil_low.i"):
        np.testing.assert_allclose(ctrl[name], paper[name], rtol=1e-7,
                                   atol=1e-9 * np.max(np.abs(paper[name])))
    assert [e.component for e in ctrl.events] == [e.component for e in paper.events] == []


def test_smoothing_fixes_the_controls_the_objective_does_not_see():
    """While the clutch is stuck the heat is 0 whatever the force that holds it: without
    smoothing those control values are arbitrary within the stiction bound (they came out
    between 0.87 and 0.92); a weight on the squared control steps holds them near the value at
    the lock (full force), without a wiggle, and leaves the heat as it was."""
    plain = problem(0.6).solve()
    r = problem(0.6, smoothing=1e-3).solve()
    assert r.success and r.objective == pytest.approx(HEAT, rel=1e-6)
    times, u = map(np.array, r.profiles["f.k"])
    stuck = u[times > r.phase_ends[0] + 1e-9]
    t0, u0 = map(np.array, plain.profiles["f.k"])
    assert np.ptp(stuck) < 0.2 * np.ptp(u0[t0 > plain.phase_ends[0] + 1e-9])
    assert np.all(stuck > 0.99) and np.all(np.diff(stuck) <= 1e-9)



def _low_clutch_after_breakaway(res):
    """The off-going clutch's events ``[(time, to_mode)]`` and the least |slip| from 2 ms to 50
    ms after its first breakaway."""
    low = [(e.time, e.to_mode) for e in res.events if e.component == "clutch_low"]
    t = np.linspace(low[0][0] + 2e-3, low[0][0] + 0.05, 400)
    return low, float(np.min(np.abs([res.at("clutch_low.w_rel", x) for x in t])))


def test_the_upshifts_off_going_clutch_all_but_sticks_again_after_its_breakaway():
    """The mode sequence a collocation of the upshift is posed on. When the low clutch breaks
    loose its friction falls from mu_s to mu_k (0.12 to 0.062) and the shafts spring back: its
    slip turns back towards zero within about 10 ms. With the paper's ramp and the model's
    Stribeck velocity (0.001 rad/s) it stays within 0.01 rad/s of sticking again without doing
    so (three phases after the steady state); with 0.003 rad/s, or with a faster cross-ramp that
    dissipates less heat, it sticks again for 1-3 ms (five phases). So a continuation in the
    Stribeck velocity on the three-phase sequence leaves the hybrid engine's sequence, and
    shifts with less heat than the ramp lie on another sequence."""
    from gearlib.systems.chariot import SIM_OPTIONS, model, scenarios
    heat = "clutch_low.tau*clutch_low.w_rel + clutch_high.tau*clutch_high.w_rel"
    sim = gearlib.Simulator(model.build(), **SIM_OPTIONS)
    paper = scenarios.run("upshift", sim)
    low, gap = _low_clutch_after_breakaway(paper)
    assert [m for _, m in low] == [-1] and 0.0 < gap < 0.01
    wide = scenarios.run("upshift", sim, sets={"Omega_stb": 0.003})
    low, _ = _low_clutch_after_breakaway(wide)
    assert [m for _, m in low] == [-1, 0, -1] and low[2][0] - low[1][0] < 3e-3
    fast = scenarios.run("upshift", gearlib.Simulator(model.build(schedule={
        "low": ([3.0, 3.5], [24.0, 0.0]), "high": ([3.0, 3.5], [0.0, 24.0])}), **SIM_OPTIONS))
    low, _ = _low_clutch_after_breakaway(fast)
    assert [m for _, m in low] == [-1, 0, -1] and low[1][0] - low[0][0] < 0.015

    def shift_heat(res):
        t = np.asarray(res.time)
        return np.trapezoid(res[heat][t >= 3.0], t[t >= 3.0])
    assert shift_heat(fast) < 0.9 * shift_heat(paper)  # 620 J against 715 J


@pytest.mark.xfail(strict=True, reason=(
    "the Chariot upshift by collocation does not converge (measured 2026-12-22: 10 intervals a "
    "phase, graded 1e-5, smoothing 0.01, consistent start: Maximum_Iterations_Exceeded at 788 J "
    "after 100 iterations; with 200 the held-control stage stops at 300 unconverged and the "
    "optimisation at 698 J, dual infeasibility 0.81, Hessian regularisation 1e4-1e5. Not the "
    "Stribeck velocity alone: with Omega_stb 0.1 or 1 rad/s it fails alike, and a continuation "
    "0.1, 0.03, 0.01, 0.003, 0.001 rad/s warm-started in primal and dual ends every step at 100 "
    "iterations (839, 770, 727, 915, 1567 J, the last in restoration). The equality Jacobian at "
    "the guess has singular values from 1e8 (the stiff shafts, h k / J) down to 1.2e-5; with the "
    "ramp's controls and phase durations held and every invariant and switching condition left "
    "out, IPOPT does not solve the collocation equations alone (restoration failed at iteration 1, "
    "graded; infeasible after 20 on equal intervals), their largest residuals at the guess (18) in the "
    "velocities of cf1 and gear5 in the long middle intervals of the both-sliding phase. From the "
    "breakaway on (first_phase=2) it converged without the lock deadline (80 iterations, 519.6 "
    "J) and not with it (520.1 J after 200). The guess's three phases pass within 0.006 rad/s of "
    "a re-stick (the test above) and the shifts with less heat re-stick (five phases); posed on "
    "those five from the single-shooting optimiser's 600-J schedule it ends infeasible)"))
def test_the_chariot_upshift_with_least_clutch_heat_converges():
    from gearlib.systems.chariot import SIM_OPTIONS, model, scenarios
    guess = scenarios.run("upshift", gearlib.Simulator(model.build(), **SIM_OPTIONS), tape=True)
    sim = gearlib.Simulator(model.build(schedule="controls"), rtol=1e-8, atol=1e-10)
    prob = MultiPhaseProblem(
        sim, guess, {"v_low.k": (0.0, 24.0), "v_high.k": (0.0, 24.0)},
        "clutch_low.tau*clutch_low.w_rel + clutch_high.tau*clutch_high.w_rel",
        control_signals={"v_low.k": "v_low.y", "v_high.k": "v_high.y"},
        path={"motor1.inductor.i": (-np.inf, 8.0)}, deadlines={1: 6.0}, intervals=10,
        first_phase=1, graded=1e-5, smoothing=0.01)
    r = prob.solve(max_iter=100, consistent_start=True)
    assert r.success and r.objective <= 574.0  # the single-shooting optimiser's best point

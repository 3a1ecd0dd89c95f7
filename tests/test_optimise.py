"""Optimisation with exact event-time gradients: closed-form optima with an active constraint,
the best-point guarantee of ``minimize``, and the Chariot schedule optimisation end to end."""
import json

import numpy as np
import pytest

import gearlib
from gearlib import Model
from gearlib.components.blocks import Step
from gearlib.components.friction import Clutch
from gearlib.components.rotational import Inertia
from gearlib.errors import GearlibError
from gearlib.optimise import minimize
from gearlib.sensitivity import Sensitivity, event_time

J1, J2, W0, MU = 1.0, 2.0, 10.0, 0.5
K = W0 * J1 * J2 / (MU * (J1 + J2))  # t_lock = t0 + K / fn  [N s]


def delayed_engagement():
    """J1 spinning at W0 against J2 at rest; the clutch closes with fn_max at step.start_time."""
    m = Model("delayed_engagement")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=W0)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=0.0)
    m.c = Clutch(mu_k=MU, cgeo=1.0, fn_max=20.0, peak=1.1)
    m.step = Step(start_time=0.5, height=1.0)
    m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.step.y, m.c.f_normalized)
    return m


@pytest.fixture(scope="module")
def sim():
    return gearlib.Simulator(delayed_engagement(), rtol=1e-11, atol=1e-13)


def lock(sim, params, mode="forward", wrt=("step.start_time", "c.fn_max", "c.mu_k", "J1.J")):
    res = sim.run(3.0, params=params, tape=True)
    f = event_time("c", 0, 0.0, 3.0, label="lock")
    return Sensitivity(sim, res, [f], list(wrt)).run(mode)["lock"]


@pytest.mark.parametrize("mode", ["forward", "adjoint"])
def test_lock_time_derivatives_match_the_closed_form(sim, mode):
    """t_lock = t0 + W0 J1 J2 / (mu fn (J1 + J2)) once the step at t0 closes the clutch."""
    t0, fn = 0.5, 20.0
    r = lock(sim, {"step.start_time": t0, "c.fn_max": fn}, mode)
    slip = K / fn
    assert r["value"] == pytest.approx(t0 + slip, rel=1e-9)
    d = r["d"]
    assert d["step.start_time"] == pytest.approx(1.0, rel=1e-8)
    assert d["c.fn_max"] == pytest.approx(-slip / fn, rel=1e-7)
    assert d["c.mu_k"] == pytest.approx(-slip / MU, rel=1e-7)
    # d/dJ1 of W0 J1 J2 / (T (J1 + J2)) = W0 J2^2 / (T (J1 + J2)^2)
    assert d["J1.J"] == pytest.approx(W0 * J2 ** 2 / (MU * fn * (J1 + J2) ** 2), rel=1e-7)


def test_least_force_that_locks_by_the_deadline(sim):
    """min fn  s.t.  t_lock(t0, fn) <= T,  t0 >= 0.2: both the bound and the lock-time
    constraint are active at the optimum t0* = 0.2, fn* = K / (T - 0.2)."""
    T, t0_min = 1.5, 0.2

    def evaluate(x, gradients):
        t0, fn = x
        r = lock(sim, {"step.start_time": t0, "c.fn_max": fn}, "forward" if gradients else "values",
                 wrt=("step.start_time", "c.fn_max"))
        dl = [r["d"]["step.start_time"], r["d"]["c.fn_max"]] if gradients else [0.0, 0.0]
        return fn, np.array([r["value"]]), np.array([0.0, 1.0]), np.array([dl])

    res = minimize(evaluate, [0.6, 30.0], [t0_min, 1.0], [1.0, 100.0], [-np.inf], [T],
                   max_iter=60, tol=1e-9, log=None)
    assert res.success, res.status
    assert res.x[0] == pytest.approx(t0_min, abs=1e-6)
    assert res.x[1] == pytest.approx(K / (T - t0_min), rel=1e-6)
    assert res.g[0] == pytest.approx(T, abs=1e-6)
    assert res.f0 == 30.0 and res.f < res.f0


def test_minimize_never_returns_worse_than_its_best_feasible_evaluation():
    """Stopped after two iterations on a curved valley, the result is at least as good as every
    feasible point IPOPT evaluated (IPOPT's own iterate need not be)."""
    def evaluate(x, gradients):
        a, b = x
        f = (1 - a) ** 2 + 100 * (b - a * a) ** 2
        g = np.array([a * a + b * b])
        df = np.array([-2 * (1 - a) - 400 * a * (b - a * a), 200 * (b - a * a)])
        return f, g, df, np.array([[2 * a, 2 * b]])

    res = minimize(evaluate, [-1.2, 1.0], [-2, -2], [2, 2], [-np.inf], [2.5], max_iter=2, log=None)
    feasible = [f for (_, f, viol) in res.history if viol <= 1e-6]
    assert res.f == pytest.approx(min(feasible), rel=0, abs=0)
    assert res.returned in ("ipopt", "best")
    if res.returned == "best":
        assert "best feasible evaluated point" in res.status


def test_minimize_rejects_inconsistent_bounds_and_a_non_finite_start():
    def evaluate(x, gradients):
        return float(x[0] ** 2), np.array([np.nan if x[0] > 5 else 0.0]), np.zeros(1), np.zeros((1, 1))

    with pytest.raises(GearlibError, match="lower bound of decision variable 0"):
        minimize(evaluate, [1.0], [2.0], [1.0], [-1.0], [1.0], log=None)
    with pytest.raises(GearlibError, match="start value of decision variable 0 .* outside"):
        minimize(evaluate, [3.0], [0.0], [1.0], [-1.0], [1.0], log=None)
    with pytest.raises(GearlibError, match="not finite at the start"):
        minimize(evaluate, [6.0], [0.0], [10.0], [-1.0], [1.0], log=None)


def test_chariot_optimiser_improves_a_poor_upshift_schedule(tmp_path):
    """A slow 2.5-s cross-ramp misses the 6.5-s deadline; a few IPOPT iterations on the clutch
    energy bring the lock before the deadline with less heat, and 'gearlib run --profile'
    reproduces the optimised run: lock time, current rating and energy from the CSV."""
    from gearlib.cli import main
    from gearlib.systems.chariot.optimise import optimise

    poor = {"low": ([3.0, 5.5], [24.0, 0.0]), "high": ([3.0, 5.5], [0.0, 24.0])}
    s = optimise("upshift", "energy", deadline=6.5, knots=2, max_iter=3, schedule=poor,
                 out=str(tmp_path / "opt"), log=None, rtol=1e-7)
    lock_before, current_before = (c["before"] for c in s["constraints"])
    assert lock_before > 6.5  # the start is infeasible
    assert s["objective_after"] < s["objective_before"]
    lock_after, current_after = (c["after"] for c in s["constraints"])
    assert lock_after <= 6.5 + 1e-6 and current_after <= 8.0
    doc = json.loads((tmp_path / "opt" / "optimal_profile.json").read_text())
    assert doc["objective_after"] == s["objective_after"]
    assert (tmp_path / "opt" / "optimal_profile.png").stat().st_size > 10_000

    out = tmp_path / "run"
    assert main(["run", "chariot", "--scenario", "upshift", "--profile",
                 str(tmp_path / "opt" / "optimal_profile.json"), "--out", str(out)]) == 0
    data = _csv_columns(out / "upshift.csv")
    events = np.genfromtxt(out / "upshift_events.csv", delimiter=",", names=True, dtype=None,
                           encoding="utf-8")
    locks = [e["time_s"] for e in np.atleast_1d(events)
             if e["component"] == "clutch_high" and int(e["to_mode"]) == 0]
    assert locks and locks[0] <= 6.5 + 1e-6
    assert np.max(data["motor_current_A"]) <= 8.0
    # the schedule really is the optimised one
    t = data["time_s"]
    knots = doc["knots"]["high"]
    np.testing.assert_allclose(np.interp(knots["times"], t, data["v_clutch_high_V"]),
                               knots["values"], atol=1e-6)
    power = (data["clutch_low.tau"] * data["clutch_low.w_rel"]
             + data["clutch_high.tau"] * data["clutch_high.w_rel"])
    energy = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    assert energy == pytest.approx(s["objective_after"], rel=2e-3)


def _csv_columns(path):
    """{name: column} of a CSV whose headers are ``name [unit]``."""
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {h.split(" [")[0]: data[:, k] for k, h in enumerate(header)}


def test_optimise_cli_rejects_bad_requests(tmp_path, capsys):
    from gearlib.cli import main
    out = str(tmp_path / "o")
    assert main(["optimise", "chariot", "--scenario", "upshift", "--objective", "comfort",
                 "--out", out]) == 2
    assert "unknown objective 'comfort'" in capsys.readouterr().err
    assert main(["optimise", "coupled_clutches", "--objective", "energy", "--out", out]) == 2
    assert "has no schedule optimisation" in capsys.readouterr().err

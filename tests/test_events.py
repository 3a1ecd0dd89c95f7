"""The event loop: every guard crossing found between output samples, the output grid, and an
event budget that grows with the horizon."""
import re
from itertools import pairwise

import numpy as np
import pytest

import gearlib
from gearlib import Model
from gearlib.components.blocks import Constant, Step
from gearlib.components.friction import BACKWARD, FORWARD, STUCK, Clutch
from gearlib.components.rotational import ConstantTorque, Fixed, IdealGear, Inertia, Spring, SpringDamper
from gearlib.errors import EventBudgetError, SimulationError


def launch(J_disk=0.002, c=2e4, d=5.0):
    """The README's launch model with a 2 N m drive on the motor: motor -> clutch -> disk ->
    gear -> shaft -> load; the clutch closes at 0.1 s."""
    m = Model("launch")
    m.motor = Inertia(J=0.01, phi0=0.0, w0=100.0)
    m.drive = ConstantTorque(tau_constant=2.0)
    m.clutch = Clutch(mu_k=0.3, mu_s=0.4, cgeo=0.05, fn_max=2000.0)
    m.disk, m.gear = Inertia(J=J_disk, phi0=0.0, w0=0.0), IdealGear(ratio=-3.5)
    m.shaft, m.load = SpringDamper(c=c, d=d), Inertia(J=0.5, phi0=0.0, w0=0.0)
    m.pedal = Step(start_time=0.1)
    m.connect(m.drive.flange, m.motor.flange_a)
    for a, b in pairwise([m.motor, m.clutch, m.disk, m.gear, m.shaft, m.load]):
        m.connect(a.flange_b, b.flange_a)
    m.connect(m.pedal.y, m.clutch.f_normalized)
    return m


@pytest.fixture(scope="module")
def ripple():
    """A 1e-5 kg m2 disk on a 1e7 N m/rad shaft: the slip carries a ripple of ~160 kHz
    (sqrt(c / J_disk) / 2 pi) that passes zero many times between two 1 ms output samples."""
    return gearlib.Simulator(launch(J_disk=1e-5, c=1e7, d=1.0), rtol=1e-8, energy=True, dense=True)


def test_no_guard_crossing_passes_unseen_between_samples(ripple):
    """In every sample of a sliding mode the slip has that mode's sign (within the event
    tolerance), and friction never does negative work. With guards checked on the output
    samples only, samples in backward mode had w_rel = +34 rad/s and the dissipated energy fell
    by 4.5e-3 J in one sample. Every sample here is a guard sample (``dense``): at least one per
    internal step of IDAS."""
    res = ripple.run(0.2)
    w, mode = res["clutch.w_rel"], res["clutch.mode"]
    # an event is located within 3 tolerances of the guard's zero, or to the resolution of
    # time there: the locator stops at a bracket of 1e-15 max(1, t), times the slip's rate
    a_rel = res["motor.a"] - res["disk.a"]
    tol = 3 * ripple.event_tol + 2e-15 * np.maximum(1.0, res.time) * np.abs(a_rel)
    back, fwd = mode == BACKWARD, mode == FORWARD
    assert np.all(w[back] <= tol[back]) and np.all(w[fwd] >= -tol[fwd])
    assert np.count_nonzero(back) > 500 and len(res.events) > 5
    diss = res["energy.dissipated"]
    assert np.min(np.diff(diss)) >= -1e-9 * diss[-1]
    assert res.stats["coarse_retries"] > 0  # the calls that stepped more often than sampled


def test_output_holds_the_grid_and_the_events():
    """Without ``dense``, the results hold one sample at each grid point ``k dt`` and the two
    sides of each event and breakpoint, however many integrator calls the run takes: 1 s of a
    stiff undamped shaft (1e8 N m/rad) stored 816,024 samples when every call's samples were
    kept."""
    sim = gearlib.Simulator(launch(c=1e8, d=0.0), rtol=1e-8)
    res = sim.run(0.2)
    assert res.stats["integrator_calls"] > 100
    grid = np.arange(201) * 1e-3
    t = res.time
    on_grid = np.abs(t[:, None] - grid[None, :]).min(axis=1) <= 1e-12
    switches = {e.time for e in res.events} | {0.1}  # the pedal's step
    assert np.all(np.abs(t[:, None] - grid[None, :]).min(axis=0) <= 1e-12)  # every grid point
    assert all(any(abs(ti - s) <= 1e-12 for s in switches) for ti in t[~on_grid])
    assert len(t) <= len(grid) + 2 * len(switches)


def test_results_do_not_depend_on_the_horizon():
    """The spans of the integrator calls follow the output grid, not the end of the run: runs
    to 0.6 s and to 1 s agree on every event and on every grid sample before 0.6 s, to well
    within their integration error (measured against a run at rtol 1e-12)."""
    def grid_values(res, names):
        k = np.round(res.time / 1e-3)
        keep = (np.abs(res.time - k * 1e-3) <= 1e-12) & (res.time < 0.6 - 1e-9)
        _, first = np.unique(k[keep], return_index=True)  # one sample per grid point
        return np.array([res[n][keep][first] for n in names])

    sim = gearlib.Simulator(launch(), rtol=1e-9)
    a, b = sim.run(0.6), sim.run(1.0)
    ref = gearlib.Simulator(launch(), rtol=1e-12, atol=1e-14).run(0.6)
    assert [(e.component, e.to_mode) for e in a.events] == \
        [(e.component, e.to_mode) for e in b.events if e.time <= 0.6]
    np.testing.assert_allclose([e.time for e in a.events],
                               [e.time for e in b.events if e.time <= 0.6], rtol=0, atol=1e-9)
    names = ("load.w", "disk.w", "clutch.tau")
    va, vb, vr = grid_values(a, names), grid_values(b, names), grid_values(ref, names)
    assert va.shape == vb.shape == vr.shape == (3, 600)
    err = np.max(np.abs(va - vr), axis=1)  # the integration error of the rtol 1e-9 runs
    assert np.all(np.max(np.abs(va - vb), axis=1) <= err)


def belt():
    """A block on a spring to ground, dragged by a heavy belt through a Stribeck clutch: a
    steady stick-slip limit cycle (27 switches per second)."""
    m = Model("belt")
    m.belt = Inertia(J=1e4, phi0=0.0, w0=1.0)
    m.clutch = Clutch(mu_k=0.3, mu_s=0.5, w_stb=0.5, cgeo=0.05, fn_max=100.0)
    m.block = Inertia(J=0.01, phi0=0.0, w0=1.0)
    m.spring, m.fix, m.force = Spring(c=100.0), Fixed(), Constant(k=1.0)
    m.connect(m.belt.flange_b, m.clutch.flange_a)
    m.connect(m.clutch.flange_b, m.block.flange_a)
    m.connect(m.block.flange_b, m.spring.flange_a)
    m.connect(m.spring.flange_b, m.fix.flange)
    m.connect(m.force.y, m.clutch.f_normalized)
    return m


def test_event_budget_grows_with_the_horizon():
    """A limit cycle runs as long as asked: 4 s of 27 switches per second is over a budget of
    40 switches per 1-s window in total, never within a window. At 10 per second it is chatter,
    stopped with the element, the rate and the option to change."""
    sim = gearlib.Simulator(belt(), max_event_rate=40.0, event_window=1.0)
    res = sim.run(4.0)
    ev = np.array([e.time for e in res.events])
    assert len(ev) > 100
    cycles = ev[2:] - ev[:-2]
    assert np.ptp(cycles[-20:]) < 1e-3 * np.mean(cycles[-20:])  # steady
    with pytest.raises(EventBudgetError, match=r"11 mode switches within 1 s of simulated time "
                       r"\(more than max_event_rate = 10 per s\) at t = .*: clutch chatters .*"
                       r"Raise max_event_rate") as err:
        gearlib.Simulator(belt(), max_event_rate=10.0).run(4.0)
    assert not err.value.result.complete and err.value.time < 1.0


@pytest.fixture(scope="module")
def stiff_breakaway():
    """A 1e-6 kg m2 disk on a 1e8 N m/rad shaft: when the stuck clutch's torque reaches its
    capacity, the relative acceleration of sliding at that instant is zero up to round-off
    (1e-4 rad/s2 against 1e15 rad/s2 per rad of shaft twist)."""
    return launch(J_disk=1e-6, c=1e8, d=1.0)


def test_breakaway_on_the_capacity_boundary_follows_the_torque(stiff_breakaway):
    """The clutch slides in the direction the torque breaks it away, whatever the round-off of
    the relative acceleration at the instant; the run used to stop there with no consistent
    mode. Every breakaway goes backward (the disk's side drags behind the motor's), friction
    never does negative work, and the clutch ends stuck with the load at the motor's speed
    through the gear."""
    res = gearlib.Simulator(stiff_breakaway, rtol=1e-8, energy=True).run(0.2)
    away = [e for e in res.events if e.from_mode == STUCK]
    assert len(away) > 5 and all(e.to_mode == BACKWARD for e in away)
    assert res["clutch.mode"][-1] == STUCK
    diss = res["energy.dissipated"]
    assert np.min(np.diff(diss)) >= -1e-9 * diss[-1]
    late = res.time > 0.15
    ratio = res["load.w"][late] / res["motor.w"][late]
    assert np.mean(ratio) == pytest.approx(-1 / 3.5, rel=1e-3)


def test_no_consistent_mode_says_which_invariant_failed_in_which_mode(stiff_breakaway, monkeypatch):
    """Without the rule above the same instant has no consistent mode; the error names each
    mode tried with the invariant that failed there, its value, rate and tolerance."""
    import importlib
    transition = importlib.import_module("gearlib.transition")
    monkeypatch.setattr(transition.ModeChoice, "marginal_failures",
                        lambda self, dae, idx, *a: list(idx))
    with pytest.raises(SimulationError) as err:
        gearlib.Simulator(stiff_breakaway, rtol=1e-8).run(0.2)
    msg = str(err.value)
    assert "no consistent mode at t = 0.13" in msg
    assert re.search(r"in \[clutch=stuck\] clutch: tau >= -tau0_max \(g = -[\d.e-]+, dg/dt = "
                     r"-[\d.e+]+, tolerance [\d.e-]+\)", msg), msg
    assert re.search(r"in \[clutch=backward\] clutch: w_rel <= 0 \(g = -?0, dg/dt = ", msg), msg


def test_recorder_keeps_one_sample_per_grid_point_and_what_it_is_told_to_keep():
    from gearlib.recorder import Recorder
    rec = Recorder(t0=1.0, dt=0.1)
    rec.add((0,), [1.0], [[0.0]], np.zeros((0, 1)), [], 0.0, keep=True)
    T = 1.0 + np.arange(1, 31) * 0.01  # ten samples per grid interval
    rec.add((0,), T, T[None, :], np.zeros((0, 30)), [], 0.0)
    rec.add((1,), [1.305], [[7.0]], np.zeros((0, 1)), [], 0.0, keep=True)  # an event
    T2 = 1.305 + np.arange(1, 5) * 0.02
    rec.add((1,), T2, T2[None, :], np.zeros((0, 4)), [], 0.0)
    assert rec.last()[1] == pytest.approx(1.385)
    rec.keep_last()
    times = np.concatenate([b[1] for b in rec.blocks])
    np.testing.assert_allclose(times, [1.0, 1.1, 1.2, 1.3, 1.305, 1.385], atol=1e-12)
    assert [b[0] for b in rec.blocks] == [(0,), (0,), (1,), (1,)]
    dense = Recorder(t0=1.0, dt=0.1, dense=True)
    dense.add((0,), T, T[None, :], np.zeros((0, 30)), [], 0.0)
    assert len(dense.blocks[0][1]) == 30

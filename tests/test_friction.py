"""Stick-slip friction: closed forms, event times, energy, MSL CoupledClutches reference."""
import contextlib
import math
import os
import sys

import numpy as np
import pytest
from scipy.integrate import quad

import gearlib
from gearlib import Model
from gearlib.components.blocks import Constant, Ramp, Step
from gearlib.components.friction import BACKWARD, FORWARD, FREE, STUCK, Brake, Clutch
from gearlib.components.rotational import (ConstantTorque, IdealGear, Inertia, Torque)
from gearlib.errors import EventBudgetError, ParameterError
from gearlib.systems.msl import coupled_clutches

sys.path.insert(0, os.path.dirname(__file__))  # tests/reference.py
import reference  # noqa: E402

#: MSL's CoupledClutches reference result, in the team's shared/reference beside the repository
REF = "msl/CoupledClutches/CoupledClutches.csv"
needs_ref = reference.needs(REF)  # the tests that read it are skipped without it, no others


def two_inertias(J1=1.0, J2=2.0, w0=10.0, mu=0.5, fn=10.0, peak=1.1):
    m = Model("lockup")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=w0)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=0.0)
    m.c = Clutch(mu_k=mu, cgeo=1.0, fn_max=fn, peak=peak)
    m.f = Constant(k=1.0)
    m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    return m


def test_lock_time_and_final_speed_of_two_inertias():
    J1, J2, w0, T = 1.0, 2.0, 10.0, 0.5 * 10.0
    res = gearlib.simulate(two_inertias(J1, J2, w0), 3.0, rtol=1e-10, atol=1e-12)
    locks = [e for e in res.events if e.to_mode == STUCK]
    assert len(res.events) == 1 and len(locks) == 1
    assert locks[0].from_mode == BACKWARD  # J2 slower than J1: w_rel = w2 - w1 < 0
    assert locks[0].time == pytest.approx(w0 * J1 * J2 / (T * (J1 + J2)), abs=1e-8)
    w_final = J1 * w0 / (J1 + J2)
    assert res.final("J1.w") == pytest.approx(w_final, rel=1e-8)
    assert res.final("J2.w") == pytest.approx(w_final, rel=1e-8)
    assert res["c.mode"][-1] == STUCK
    # while sliding the friction torque opposes the slip and has the kinetic magnitude
    sliding = res["c.mode"] == BACKWARD
    np.testing.assert_allclose(res["c.tau"][sliding], -T)


# ---- a lock where the slip is nonlinear in time: Stribeck law against an independent solution --
#: (mu_k, mu_s, w_stb [rad/s]) of mu(w) = mu_k + (mu_s - mu_k) exp(-w / w_stb) (Eq. 15, delta = 1)
STRIBECK_LOCK = {
    "drop": (0.3, 0.5, 0.01),  # the paper's Stribeck drop: from 0.5 to 0.3 within ~0.05 rad/s
    "rise": (0.3, 0.1, 0.5),   # mu_s < mu_k: friction rising with slip (a positive mu-v slope)
}


@pytest.mark.parametrize("law", sorted(STRIBECK_LOCK))
@pytest.mark.parametrize("w1, w2", [(10.0, 0.0), (0.0, 7.0)])
def test_stribeck_lock_time_and_speed_against_quadrature(law, w1, w2):
    """Two free inertias J1, J2 coupled by a clutch with constant fn and a Stribeck law: while it
    slides, ``d(w_rel)/dt = -(1/J1 + 1/J2) cgeo fn mu(|w_rel|) sign(w_rel)``, so with
    ``k = (1/J1 + 1/J2) cgeo fn`` the slip reaches zero at

        t_lock = integral_0^|w_rel(0)| dw / (k mu(w))
               = (|w_rel(0)| + w_stb ln((mu_k + (mu_s - mu_k) exp(-|w_rel(0)| / w_stb)) / mu_s))
                 / (k mu_k)                                   (delta = 1, closed form)

    (scipy's ``quad`` of the integral confirms the closed form). Then the clutch holds: without
    external torque a stuck clutch transmits none, within its capacity peak mu_s cgeo fn. Momentum
    ``J1 w1 + J2 w2`` is conserved in every mode (the friction torque acts equally and oppositely),
    so both speeds end at ``w_c = (J1 w1(0) + J2 w2(0)) / (J1 + J2)``.

    Unlike the Coulomb lock above, the slip is nonlinear in time at the lock: its curvature there
    is ``w'' = k^2 mu(0) mu'(0)``, ``mu'(0) = (mu_k - mu_s) / w_stb``, so the chord through two
    samples dt = 1 ms apart misses the zero by about ``|w''| dt^2 / 8`` (2.8e-4 rad/s for the drop,
    1.1e-6 rad/s for the rise, against an event tolerance of 1e-10 rad/s): the event locator must
    iterate to find the lock. For the rise, ``|w_rel|`` is convex in time and the chord lands
    beyond the zero; an event locator that accepted a crossing 1e4 event tolerances from zero
    puts the lock there, where the clutch cannot stick (it still slips), and the clutch reverses
    before it locks late. (For the drop the chord lands before the zero; accepting it early is
    no mode change and the engine locates the crossing again from there.)

    Bounds, from the reference and the simulator's tolerances, not from measured digits: the
    lock is located where the sliding mode's invariant ``g = +-w_rel`` shifted by
    ``2 event_tol w_nominal`` crosses zero, to 0.5 event_tol w_nominal, so |w_rel| <= 3 event_tol
    w_nominal there; IDAS keeps the local error of each step within rtol, the global error in
    the slip accumulated over the run is larger (allowed: 1e3 rtol |w_rel(0)|). A slip error dw
    at the lock shifts it by dw / |d(w_rel)/dt| = dw / (k mu(0)). The common speed after the
    lock is w_c to within the slip dropped at the lock (<= 3 event_tol w_nominal: one side's
    speed is kept) and the momentum drift of the integration (allowed: 10 rtol |w_rel(0)|)."""
    J1, J2, cgeo, fn = 1.0, 2.0, 1.0, 10.0
    mu_k, mu_s, w_stb = STRIBECK_LOCK[law]
    rtol, event_tol, w_nominal = 1e-12, 1e-10, 1.0
    k = (1.0 / J1 + 1.0 / J2) * cgeo * fn
    w0 = abs(w2 - w1)

    def mu(w):
        return mu_k + (mu_s - mu_k) * math.exp(-w / w_stb)

    t_ref = (w0 + w_stb * math.log((mu_k + (mu_s - mu_k) * math.exp(-w0 / w_stb)) / mu_s)) \
        / (k * mu_k)
    t_quad, q_err = quad(lambda w: 1.0 / (k * mu(w)), 0.0, w0, epsabs=1e-13, epsrel=1e-12,
                         limit=200, points=(w_stb, 10.0 * w_stb))
    dt_tol = (3.0 * event_tol * w_nominal + 1e3 * rtol * w0) / (k * mu(0.0))
    w_tol = 3.0 * event_tol * w_nominal + 10.0 * rtol * w0
    assert q_err < 1e-3 * dt_tol and abs(t_quad - t_ref) < 1e-3 * dt_tol

    m = Model("stribeck_lock")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=w1)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=w2)
    rising = pytest.warns(UserWarning, match="friction rises with slip speed")
    with rising if mu_s < mu_k else contextlib.nullcontext():
        m.c = Clutch(mu_k=mu_k, mu_s=mu_s, w_stb=w_stb, delta=1.0, cgeo=cgeo, fn_max=fn,
                     peak=1.1, w_nominal=w_nominal)
    m.f = Constant(k=1.0)
    m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    res = gearlib.Simulator(m, rtol=rtol, atol=1e-14, event_tol=event_tol).run(t_ref + 0.5)

    # one switch: the slip decays monotonically to zero and the clutch holds from then on
    sliding = FORWARD if w2 > w1 else BACKWARD  # w_rel = w2 - w1
    assert [(e.component, e.from_mode, e.to_mode) for e in res.events] == [("c", sliding, STUCK)]
    t_lock = res.events[0].time
    assert abs(t_lock - t_ref) <= dt_tol, (t_lock - t_ref, dt_tol)
    assert np.all(res["c.mode"][res.time > t_lock] == STUCK)
    # the speed at the lock and at the end: momentum conserved, the slip gone
    w_c = (J1 * w1 + J2 * w2) / (J1 + J2)
    for name in ("J1.w", "J2.w"):
        assert abs(res.at(name, t_lock) - w_c) <= w_tol, (name, res.at(name, t_lock) - w_c, w_tol)
        assert abs(res.final(name) - w_c) <= w_tol, (name, res.final(name) - w_c, w_tol)
    # while sliding, the slip stays on its side of zero (no lock before the one located)
    before = res.time < t_lock
    assert np.all(np.sign(res["c.w_rel"][before]) == np.sign(w2 - w1))


def test_stuck_clutch_transmits_the_analytic_reaction_torque():
    J1, J2, T = 0.5, 1.5, 2.0
    m = Model("stuck")
    m.src = ConstantTorque(tau_constant=T)
    m.J1 = Inertia(J=J1, phi0=0.0, w0=0.0)
    m.c = Clutch(mu_k=0.5, cgeo=1.0, fn_max=100.0)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=0.0)
    m.f = Constant(k=1.0)
    m.connect(m.src.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    sim = gearlib.Simulator(m, rtol=1e-10, atol=1e-12)
    res = sim.run(1.0)
    assert np.all(res["c.mode"] == STUCK) and not res.events
    # stuck: one state (the hold merges both sides)
    assert len(sim.modes.dae((STUCK,)).state_vars) == 2
    # J2 is dragged along by -tau (flange_b.tau = tau acts on the clutch)
    np.testing.assert_allclose(res["c.tau"], -J2 * T / (J1 + J2), rtol=1e-12)
    np.testing.assert_allclose(res["J2.w"], T / (J1 + J2) * res.time, rtol=1e-9, atol=1e-12)


def test_breakaway_under_ramped_torque_at_the_exact_capacity():
    mu, fn, peak, slope = 0.4, 50.0, 1.3, 20.0  # capacity 26 N m, reached at 1.3 s
    m = Model("breakaway")
    m.ramp = Ramp(height=slope * 3.0, duration=3.0)
    m.torque = Torque()
    m.J = Inertia(J=0.8, phi0=0.0, w0=0.0)
    m.brake = Brake(mu_k=mu, cgeo=1.0, fn_max=fn, peak=peak)
    m.f = Constant(k=1.0)
    m.connect(m.ramp.y, m.torque.tau)
    m.connect(m.torque.flange, m.J.flange_a)
    m.connect(m.J.flange_b, m.brake.flange_a)
    m.connect(m.f.y, m.brake.f_normalized)
    res = gearlib.simulate(m, 2.0, rtol=1e-10, atol=1e-12)
    assert [(e.from_mode, e.to_mode) for e in res.events] == [(STUCK, FORWARD)]
    t_b = peak * mu * fn / slope
    assert res.events[0].time == pytest.approx(t_b, abs=1e-8)
    # after breakaway: J a = slope t - mu fn, starting from rest at t_b
    t = res.time[res.time > t_b + 1e-6]
    w = (slope / 2 * (t ** 2 - t_b ** 2) - mu * fn * (t - t_b)) / 0.8
    np.testing.assert_allclose(res["J.w"][res.time > t_b + 1e-6], w, rtol=1e-7, atol=1e-9)
    # stuck: the brake holds exactly the applied torque
    stuck = res.time < t_b - 1e-6
    np.testing.assert_allclose(res["brake.tau"][stuck], slope * res.time[stuck], rtol=1e-10, atol=1e-12)


def test_energy_balance_across_many_events():
    sim = gearlib.Simulator(coupled_clutches(), rtol=1e-10, atol=1e-12, energy=True, dt=5e-4)
    res = sim.run(1.5)
    assert len(res.events) >= 9
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    throughput = E[0] + np.max(np.abs(S)) + D[-1]
    assert np.max(np.abs(E - E[0] - S + D)) / throughput < 1e-6
    assert np.all(np.diff(D) >= -1e-12)  # friction only dissipates


def test_coupled_clutches_closed_form_before_clutch2_engages():
    res = gearlib.simulate(coupled_clutches(), 0.4, rtol=1e-11, atol=1e-13)
    t = res.time
    np.testing.assert_allclose(res["J2.w"], 25 / math.pi * np.sin(0.4 * math.pi * t), atol=1e-9)
    # J1 = 10 + (10 sin(10 pi t) integral) - J2 motion
    w1 = 10 + (1 - np.cos(10 * math.pi * t)) / math.pi - 25 / math.pi * np.sin(0.4 * math.pi * t)
    np.testing.assert_allclose(res["J1.w"], w1, atol=1e-9)
    assert np.all(res["J3.w"] == 0) and np.all(res["clutch2.mode"] == FREE)


def _reference():
    ref = np.genfromtxt(reference.require(REF), delimiter=",", names=True)
    t = ref["time"]
    keep = np.r_[np.diff(t) > 0, True]  # events are stored twice: keep the value after
    ref = ref[keep]
    w = {"J1.w": ref["J1w"]}
    w["J2.w"] = w["J1.w"] + ref["clutch1w_rel"]
    w["J3.w"] = w["J2.w"] + ref["clutch2w_rel"]
    w["J4.w"] = w["J3.w"] + ref["clutch3w_rel"]
    events = []
    for k in (1, 2, 3):
        mode = ref[f"clutch{k}mode"]
        for i in np.nonzero(np.diff(mode) != 0)[0]:
            events.append((f"clutch{k}", ref["time"][i + 1], int(mode[i]), int(mode[i + 1])))
    return ref["time"], w, ref, events


@pytest.fixture(scope="module")
def cc_result():
    sim = gearlib.Simulator(coupled_clutches(), rtol=1e-11, atol=1e-13, dt=5e-4)
    return sim.run(1.5)


@needs_ref
def test_coupled_clutches_speeds_within_the_msl_tube(cc_result):
    t, w, _, _ = _reference()
    for name, ref_w in w.items():
        ours = np.array([cc_result.at(name, x) for x in t])
        tube = 2e-3 * max(np.ptp(ref_w), 1e-12)
        assert np.max(np.abs(ours - ref_w)) < tube, name


@needs_ref
def test_coupled_clutches_mode_sequence_and_event_times(cc_result):
    t, _, ref, ref_events = _reference()
    ours = [(e.component, e.time, e.from_mode, e.to_mode) for e in cc_result.events]
    ref_events = sorted(ref_events, key=lambda e: e[1])
    assert [(c, a, b) for c, _, a, b in ours] == [(c, a, b) for c, _, a, b in ref_events]
    for (c, t_ours, a, b), (_, t_ref, _, _) in zip(ours, ref_events, strict=True):
        if b != STUCK:
            # engage, release and breakaway depend on inputs and torques: direct comparison
            assert abs(t_ours - t_ref) < 1e-6, (c, a, b, t_ours, t_ref)
        else:
            # a lock happens when w_rel reaches zero; the reference's own speed error (DASSL,
            # tolerance 1e-6) shifts it by dw/a_rel. Compare after removing that shift, measured
            # 2 ms before the lock.
            i = int(np.searchsorted(t, t_ref - 2e-3))
            dw = ref[f"{c}w_rel"][i] - cc_result.at(f"{c}.w_rel", t[i])
            a_rel = (cc_result.at(f"{c}.w_rel", t_ours - 1e-4)
                     - cc_result.at(f"{c}.w_rel", t_ours - 2e-4)) / 1e-4
            assert abs(t_ours - (t_ref + dw / a_rel)) < 1e-6, (c, t_ours, t_ref, dw, a_rel)


# ---- bad input ----------------------------------------------------------------------------------
def test_negative_normal_force_parameter():
    m = two_inertias(fn=-5.0)
    with pytest.raises(ParameterError, match=r"c\.fn_max .* must be >= 0"):
        gearlib.Simulator(m)


def test_peak_below_one_is_rejected():
    with pytest.raises(ParameterError, match=r"c\.peak.*must be >= 1"):
        gearlib.Simulator(two_inertias(peak=0.9))


def test_mu_s_below_mu_k_warns():
    with pytest.warns(UserWarning, match=r"mu_s = 0.1 < mu_k = 0.2"):
        Clutch(mu_k=0.2, mu_s=0.1, cgeo=1.0)


def test_geometry_must_be_given_once():
    with pytest.raises(ParameterError, match="either cgeo or all of n_disks"):
        Clutch(mu_k=0.2)
    with pytest.raises(ParameterError, match="r_inner .* must be smaller"):
        Clutch(mu_k=0.2, n_disks=4, r_outer=0.02, r_inner=0.05)


def test_event_budget_names_the_chattering_component():
    sim = gearlib.Simulator(coupled_clutches(), max_events=6, dt=5e-4)
    with pytest.raises(EventBudgetError, match=r"budget of 6 mode switches .* clutch1 chatters "
                                               r"\(4 switches") as info:
        sim.run(1.5)
    err = info.value
    assert err.result is not None and 1.0 < err.result.t_end < 1.01
    assert len(err.result.events) == 7  # the seventh switch exceeds the budget


def _geared_loop(ratio=2.0, T=0.1):
    """J1 and J2 geared (housing fixed); clutches A (J1-J3) and B (J2-J3) close a loop."""
    m = Model("loop")
    m.src = ConstantTorque(tau_constant=T)
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.g = IdealGear(ratio=ratio)
    m.J2 = Inertia(J=1.0)
    m.J3 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.cA = Clutch(mu_k=0.5, cgeo=1.0, fn_max=100.0)
    m.cB = Clutch(mu_k=0.5, cgeo=1.0, fn_max=100.0)
    m.f = Constant(k=1.0)
    m.connect(m.src.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.g.flange_a)
    m.connect(m.g.flange_b, m.J2.flange_a)
    m.connect(m.J1.flange_b, m.cA.flange_a)
    m.connect(m.cA.flange_b, m.J3.flange_a)
    m.connect(m.J2.flange_b, m.cB.flange_a)
    m.connect(m.cB.flange_b, m.J3.flange_b)
    m.connect(m.f.y, m.cA.f_normalized)
    m.connect(m.f.y, m.cB.f_normalized)
    return m


def test_two_stuck_clutches_in_a_geared_loop_brake_the_mechanism():
    """Both clutches applied act as a brake (paper): the loop stalls, statics give the torques."""
    r, T = 2.0, 0.1
    res = gearlib.simulate(_geared_loop(r, T), 1.0)
    assert not res.events
    assert np.all(res["cA.mode"] == STUCK) and np.all(res["cB.mode"] == STUCK)
    assert np.all(res["J1.w"] == 0) and np.all(res["J3.w"] == 0)
    np.testing.assert_allclose(res["cA.tau"], -r * T / (r - 1), rtol=1e-12)
    np.testing.assert_allclose(res["cB.tau"], r * T / (r - 1), rtol=1e-12)


def _parallel_pack(fn_b=30.0, ratio=None, drive=200.0, w1=5.0, peak=1.0, source=None):
    """J1 (1 kg m2, ``w1`` = 5 rad/s, driven by a torque ramping at ``drive`` / 10 s = 20 N m/s,
    or by the signal ``source``) and J2 (1 kg m2, at rest) joined by two clutches (mu_k 0.5,
    cgeo 1 m, fn_max 10 N and ``fn_b``, ``peak``) engaged from the start. With ``ratio``, clutch
    B sits between two gears of that ratio (phi_B = phi_A / ratio)."""
    m = Model("pack")
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=w1)
    m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.cA = Clutch(mu_k=0.5, cgeo=1.0, fn_max=10.0, peak=peak)
    m.cB = Clutch(mu_k=0.5, cgeo=1.0, fn_max=fn_b, peak=peak)
    m.f = Constant(k=1.0)
    m.drive = Torque()
    m.ramp = source if source is not None else Ramp(height=drive, duration=10.0)
    m.connect(m.ramp.y, m.drive.tau)
    m.connect(m.drive.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.cA.flange_a)
    m.connect(m.cA.flange_b, m.J2.flange_a)
    if ratio is None:
        m.connect(m.J1.flange_b, m.cB.flange_a)
        m.connect(m.cB.flange_b, m.J2.flange_a)
    else:
        m.g1 = IdealGear(ratio=ratio)
        m.g2 = IdealGear(ratio=ratio)
        m.connect(m.J1.flange_b, m.g1.flange_a)
        m.connect(m.g1.flange_b, m.cB.flange_a)
        m.connect(m.cB.flange_b, m.g2.flange_b)
        m.connect(m.g2.flange_a, m.J2.flange_b)
    for c in (m.cA, m.cB):
        m.connect(m.f.y, c.f_normalized)
    return m


def test_parallel_clutches_share_the_torque_in_proportion_to_their_capacities():
    """While both slide, the slip s = w1 - w2 obeys s' = 20 t - 40 (kinetic torques 5 + 15 N m on
    each inertia): they lock together at 10 t^2 - 40 t + 5 = 0. Locked, J1 and J2 turn at (5 + 10
    t^2) / 2 and the pack carries J2's torque, 10 t N m, which rigid-body mechanics does not split:
    each clutch carries the same fraction of its capacity (5 and 15 N m), so both break away
    together when 10 t reaches their sum, at t = 2 s."""
    res = gearlib.Simulator(_parallel_pack(), rtol=1e-10, atol=1e-12, energy=True).run(3.0)
    t_lock = (40 - math.sqrt(1400)) / 20
    assert [(e.component, e.to_mode) for e in res.events] == [
        ("cA", STUCK), ("cB", STUCK), ("cA", BACKWARD), ("cB", BACKWARD)]
    assert res.events[0].time == pytest.approx(t_lock, abs=1e-8)
    assert res.events[1].time == res.events[0].time
    assert res.events[2].time == pytest.approx(2.0, abs=1e-6)
    assert res.events[3].time == res.events[2].time
    t = res.time
    held = (t > t_lock + 1e-6) & (t < 2.0 - 1e-6)
    assert held.sum() > 1000
    tA, tB = res["cA.tau"][held], res["cB.tau"][held]
    np.testing.assert_allclose(tA + tB, -10 * t[held], rtol=1e-8)
    np.testing.assert_allclose(tB, 3 * tA, rtol=1e-9)
    np.testing.assert_allclose(res["J1.w"][held], (5 + 10 * t[held] ** 2) / 2, rtol=1e-8)
    assert np.all(res["cA.w_rel"][held] == 0) and np.all(res["cB.w_rel"][held] == 0)
    after = t > 2.0 + 1e-6
    np.testing.assert_allclose(res["cA.tau"][after], -5.0, rtol=1e-12)
    np.testing.assert_allclose(res["cB.tau"][after], -15.0, rtol=1e-12)
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    np.testing.assert_allclose(E - E[0], S - D, atol=1e-6 * S[-1])


def test_a_loop_of_stuck_clutches_across_gears_shares_its_torque_as_springs_would():
    """Clutch B between gears of ratio 2 turns at half clutch A's slip (h_B = h_A / 2): the loop's
    torque splits as by springs of stiffness proportional to capacity, tau_A / (2 cap_A) = tau_B /
    cap_B, and J2 receives tau_A + tau_B / 2 (closed forms with capacities 5 and 15 N m)."""
    res = gearlib.Simulator(_parallel_pack(ratio=2.0), rtol=1e-10, atol=1e-12).run(0.85)
    assert [(e.component, e.to_mode) for e in res.events] == [("cA", STUCK), ("cB", STUCK)]
    t = res.time
    held = t > res.events[0].time + 1e-6
    tA, tB = res["cA.tau"][held], res["cB.tau"][held]
    np.testing.assert_allclose(tB, tA * 15.0 / (2 * 5.0), rtol=1e-9)
    np.testing.assert_allclose(tA + tB / 2, -10 * t[held], rtol=1e-8)  # J2 at half the drive


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["drive_up", "drive_down"])
def test_a_saturated_element_of_a_stuck_loop_carries_its_capacity(sign):
    """The loop across gears of ratio 2 with the drive ``sign`` 20 t N m. Both clutches slide
    (kinetic 5 and 15 N m, B's reaching J1 and J2 halved by the gears): the slip s = w1 - w2
    obeys s' = sign 20 t - 25, so they lock at 5 + sign 10 t^2 - 25 t = 0, and J1, J2 turn
    together at w = (5 + sign 10 t^2) / 2 (the gears pass B's torque to both sides alike), the
    loop carrying J2's torque: -tau_A - tau_B / 2 = sign 10 t. Shared as by springs,
    tau_A = -sign 40 t / 7 reaches clutch A's 5 N m at 0.875 s. Then B alone holds the loop and
    pins A's slip at zero: A slides at its kinetic torque at zero slip, tau_A = -sign 5 N m (the
    sign it carried), dissipating nothing, and B carries the rest, tau_B = sign 2 (5 - 10 t),
    until that reaches B's 15 N m at 1.25 s and both slide, J1 driven ahead of J2.

    Bounds: an event is located where its guard is 1.5 to 3 event_tol nominal beyond its
    boundary (the guard is shifted by 2 event_tol nominal and located to event_tol nominal), so
    within 3 event_tol nominal / rate of the closed-form time (nominal 5 N m for A, rate 40/7
    N m/s; 15 N m and 20 N m/s for B); speeds, torques and the energies of the pinned phase to
    the integration's rtol (1e-10) with margin (1e-8)."""
    tol = 1e-10  # the Simulator's default event_tol
    res = gearlib.Simulator(_parallel_pack(ratio=2.0, drive=sign * 200.0), rtol=1e-10, atol=1e-12,
                            energy=True).run(1.5)
    slide = BACKWARD if sign > 0 else FORWARD  # w_rel = w2 - w1, J2 dragged by the loop
    assert [(e.component, e.from_mode, e.to_mode) for e in res.events] == [
        ("cA", BACKWARD, STUCK), ("cB", BACKWARD, STUCK), ("cA", STUCK, slide), ("cB", STUCK, slide)]
    t_lock = (25 - math.sqrt(625 - sign * 200)) / (sign * 20)
    assert abs(res.events[0].time - t_lock) < 1e-8 and res.events[1].time == res.events[0].time
    assert abs(res.events[2].time - 0.875) <= 3 * tol * 5.0 / (40 / 7)
    assert abs(res.events[3].time - 1.25) <= 3 * tol * 15.0 / 20.0
    t = res.time
    pinned = (t > 0.875 + 1e-6) & (t < 1.25 - 1e-6)
    assert pinned.sum() > 300
    tp = t[pinned]
    np.testing.assert_allclose(res["cA.tau"][pinned], -sign * 5.0, rtol=1e-12)
    np.testing.assert_allclose(res["cB.tau"][pinned], sign * 2 * (5 - 10 * tp), rtol=1e-9)
    assert np.all(res["cA.w_rel"][pinned] == 0) and np.all(res["cB.w_rel"][pinned] == 0)
    assert np.all(res["cA.mode"][pinned] == slide) and np.all(res["cB.mode"][pinned] == STUCK)
    w = (5 + sign * 10 * tp ** 2) / 2
    for name in ("J1.w", "J2.w"):
        np.testing.assert_allclose(res[name][pinned], w, rtol=1e-8)
    # energy: nothing dissipated at zero slip; the stored energy w^2 grows by what the drive
    # supplies, E - E_a = S - S_a = w^2 - w_a^2
    E, S, D = (res[f"energy.{k}"][pinned] for k in ("stored", "supplied", "dissipated"))
    assert np.all(D == D[0]) and D[0] > 0
    np.testing.assert_allclose(E - E[0], w ** 2 - w[0] ** 2, rtol=1e-8, atol=1e-8 * E[-1])
    np.testing.assert_allclose(S - S[0], E - E[0], rtol=1e-8, atol=1e-8 * E[-1])
    Ea, Sa, Da = (res[f"energy.{k}"] for k in ("stored", "supplied", "dissipated"))
    np.testing.assert_allclose(Ea - Ea[0], Sa - Da, atol=1e-6 * Sa[-1])
    # after 1.25 s both slide at their kinetic torques, in the drive's direction
    after = t > 1.25 + 1e-6
    np.testing.assert_allclose(res["cA.tau"][after], -sign * 5.0, rtol=1e-12)
    np.testing.assert_allclose(res["cB.tau"][after], -sign * 15.0, rtol=1e-12)
    assert np.all(sign * res["cA.w_rel"][after] < 0)


@pytest.mark.parametrize("peak", [1.0, 1.25])
def test_a_pinned_element_sticks_back_when_the_loop_asks_less_than_its_capacity(peak):
    """The loop across gears of ratio 2 at rest, stuck, driven by tau = 24 sin(pi t) N m: J1 and
    J2 turn together at w = 12 (1 - cos(pi t)) / pi and the loop carries J2's half of the
    drive, -tau_A - tau_B / 2 = tau / 2, split tau_A = -2 tau / 7, tau_B = -3 tau / 7 while both
    hold. A's share reaches its capacity 5 peak N m where sin(pi t1) = 17.5 peak / 24; A is
    pinned (B holds the loop) and carries its kinetic torque at zero slip, -5 sign(tau) N m
    (below the capacity with peak > 1), B the rest, tau_B = -tau - 2 tau_A (at most 14 N m, within
    its 15 peak), until A's share falls back to its capacity at 1 - t1 and A sticks again; the
    same in the other direction at 1 + t1 and 2 - t1. Nothing slips, so nothing is dissipated:
    the stored energy w^2 is what the drive supplied. Event times within 3 event_tol nominal /
    rate of the closed form, as above (nominal 5 N m, rate (2/7) 24 pi |cos(pi t1)|)."""
    from gearlib.components.blocks import Sine
    a, tol = 24.0, 1e-10
    m = _parallel_pack(ratio=2.0, w1=0.0, peak=peak, source=Sine(amplitude=a, f=0.5))
    res = gearlib.Simulator(m, rtol=1e-10, atol=1e-12, energy=True).run(2.0)
    t1 = math.asin(17.5 * peak / a) / math.pi
    ref = [(STUCK, BACKWARD, t1), (BACKWARD, STUCK, 1 - t1), (STUCK, FORWARD, 1 + t1),
           (FORWARD, STUCK, 2 - t1)]
    assert [(e.component, e.from_mode, e.to_mode) for e in res.events] == \
        [("cA", a_, b_) for a_, b_, _ in ref]
    bound = 3 * tol * 5.0 / (2 / 7 * a * math.pi * math.cos(math.pi * t1))
    for e, (_, _, t_ref) in zip(res.events, ref, strict=True):
        assert abs(e.time - t_ref) <= bound, (e, t_ref, bound)
    t = res.time
    tau = a * np.sin(math.pi * t)
    pinned = np.zeros_like(t, dtype=bool)
    for lo, hi in ((t1, 1 - t1), (1 + t1, 2 - t1)):
        pinned |= (t > lo + 1e-6) & (t < hi - 1e-6)
    held = ~pinned & np.all([np.abs(t - r) > 1e-6 for _, _, r in ref], axis=0)
    assert pinned.sum() > 300 and held.sum() > 300
    np.testing.assert_allclose(res["cA.tau"][pinned], -5.0 * np.sign(tau[pinned]), rtol=1e-12)
    np.testing.assert_allclose(res["cB.tau"][pinned], -tau[pinned] + 10.0 * np.sign(tau[pinned]),
                               rtol=1e-9, atol=1e-9 * a)
    np.testing.assert_allclose(res["cA.tau"][held], -2 * tau[held] / 7, rtol=1e-9, atol=1e-9 * a)
    np.testing.assert_allclose(res["cB.tau"][held], -3 * tau[held] / 7, rtol=1e-9, atol=1e-9 * a)
    assert np.all(res["cA.w_rel"] == 0) and np.all(res["cB.w_rel"] == 0)
    w = a / 2 * (1 - np.cos(math.pi * t)) / math.pi
    np.testing.assert_allclose(res["J1.w"], w, rtol=1e-8, atol=1e-8 * a)
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    assert np.all(D == 0)
    np.testing.assert_allclose(E, w ** 2, rtol=1e-8, atol=1e-8 * np.max(E))
    np.testing.assert_allclose(S, E, rtol=1e-8, atol=1e-8 * np.max(E))


def test_a_pinned_element_in_the_derivatives():
    """At 1 s clutch A is pinned in the loop across gears: tau_A = -mu_k cgeo fn_A and
    tau_B = 2 (mu_k cgeo fn_A - 10 t), so d tau_A / d cA.fn_max = -0.5, d tau_B / d cA.fn_max =
    1.0 and neither depends on cB.fn_max (B only holds), forward and adjoint."""
    from gearlib.sensitivity import Sensitivity, at
    sim = gearlib.Simulator(_parallel_pack(ratio=2.0), rtol=1e-10, atol=1e-12)
    res = sim.run(1.2, tape=True)
    for mode in ("forward", "adjoint"):
        r = Sensitivity(sim, res, [at("cA.tau", 1.0), at("cB.tau", 1.0)],
                        ["cA.fn_max", "cB.fn_max"]).run(mode)
        assert r["cA.tau@1"]["d"]["cA.fn_max"] == pytest.approx(-0.5, rel=1e-9)
        assert r["cB.tau@1"]["d"]["cA.fn_max"] == pytest.approx(1.0, rel=1e-9)
        assert abs(r["cA.tau@1"]["d"]["cB.fn_max"]) < 1e-12
        assert abs(r["cB.tau@1"]["d"]["cB.fn_max"]) < 1e-12


def test_parallel_clutches_share_in_the_derivatives_too():
    """d cA.tau(1 s) / d cB.fn_max through the lock: tau_A = -10 t * 5 / (5 + fn_b / 2), so
    -10 * 5 * (-1/2) / 20^2 = 0.0625 at fn_b = 30 N, forward and adjoint."""
    from gearlib.sensitivity import Sensitivity, at
    sim = gearlib.Simulator(_parallel_pack(), rtol=1e-10, atol=1e-12)
    res = sim.run(1.5, tape=True)
    for mode in ("forward", "adjoint"):
        r = Sensitivity(sim, res, [at("cA.tau", 1.0)], ["cB.fn_max"]).run(mode)
        assert r["cA.tau@1"]["d"]["cB.fn_max"] == pytest.approx(0.0625, rel=1e-7)


# ---- MSL Rotational.Examples.Friction ----------------------------------------------------------
@pytest.fixture(scope="module")
def friction_result():
    from gearlib.systems.msl import friction
    sim = gearlib.Simulator(friction(), rtol=1e-10, atol=1e-12, energy=True)
    return sim.run(3.0)


def test_msl_friction_brake_holds_and_clutch_slides_at_the_kinetic_torque(friction_result):
    res = friction_result
    brake_lock = [e.time for e in res.events if e.component == "brake" and e.to_mode == STUCK]
    assert len(brake_lock) == 1
    t = res.time
    after = t > brake_lock[0] + 1e-9
    assert np.all(res["brake.mode"][after] == STUCK)
    assert np.all(res["inertia1.w"][after] == 0.0)  # a stuck brake is a rigid constraint
    # drive off (t > 0.5 s) and clutch sliding: inertia3 decelerates by mu fn cgeo / J3 = 80 rad/s^2
    slip = [e.time for e in res.events if e.component == "clutch"]
    t_free, t_lock = slip[-2], slip[-1]
    assert 0.5 < t_free < 0.6 and 1.5 < t_lock < 1.8
    sel = (t > t_free + 1e-3) & (t < t_lock - 1e-3)
    np.testing.assert_allclose(res["inertia3.a"][sel], -80.0, rtol=1e-12)
    w3 = res["inertia3.w"][sel]
    np.testing.assert_allclose(w3, w3[0] - 80.0 * (t[sel] - t[sel][0]), rtol=1e-8, atol=1e-8)


def test_msl_friction_oscillation_after_the_clutch_locks(friction_result):
    res = friction_result
    t_lock = [e.time for e in res.events if e.component == "clutch"][-1]
    t = res.time
    sel = t > t_lock + 1e-6
    np.testing.assert_allclose(res["inertia3.w"][sel], res["inertia2.w"][sel], rtol=0, atol=1e-12)
    # inertia1 held by the brake: J = 1.05 on the spring-damper, analytic damped frequency
    J, c, d = 1.05, 160.0, 1.0
    wd = math.sqrt(c / J - (d / (2 * J)) ** 2)
    w = res["inertia2.w"][sel]
    k = np.nonzero((w[:-1] > 0) & (w[1:] <= 0))[0]
    ts = t[sel]
    tz = ts[k] - w[k] * (ts[k + 1] - ts[k]) / (w[k + 1] - w[k])
    assert len(tz) >= 2
    assert np.mean(np.diff(tz)) == pytest.approx(2 * math.pi / wd, rel=1e-6)


def test_msl_friction_energy_balance(friction_result):
    res = friction_result
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    throughput = E[0] + np.max(np.abs(S)) + D[-1]
    assert np.max(np.abs(E - E[0] - S + D)) / throughput < 1e-6


# ---- friction laws along sliding runs ------------------------------------------------------------
def _slipping_pair(clutch, w1=0.0, w2=20.0, J1=1.0, J2=2.0):
    """J1 -> clutch -> J2, the normal force ramped from 30 % to 100 % of fn_max over 1 s, so fn
    varies while the clutch slides from |w_rel| = 20 rad/s down to the lock."""
    m = Model("slip")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=w1)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=w2)
    m.c = clutch
    m.f = Ramp(height=0.7, offset=0.3, duration=1.0)
    m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    return m


def _check_sliding(res, cgeo, mu_of_w, J1=1.0, J2=2.0, w1=0.0, w2=20.0):
    """At every sliding sample: tau = sign(w_rel) cgeo fn mu(|w_rel|), and that torque is what
    accelerates both inertias (J1 a1 = tau, J2 a2 = -tau; momentum conserved)."""
    mode = res["c.mode"]
    slide = (mode == FORWARD) | (mode == BACKWARD)
    assert slide.sum() > 100
    w, fn, tau = res["c.w_rel"][slide], res["c.fn"][slide], res["c.tau"][slide]
    # the direction of the mode (at the lock instant w_rel is zero to the event tolerance, and
    # may be just across zero: the law is evaluated at the slip clipped to the mode's domain)
    direction = np.where(mode[slide] == FORWARD, 1.0, -1.0)
    moving = np.abs(w) > 1e-9
    assert np.all(np.sign(w[moving]) == direction[moving])
    np.testing.assert_allclose(fn, 500.0 * (0.3 + 0.7 * np.minimum(res.time[slide], 1.0)), rtol=1e-13)
    expected = direction * cgeo * fn * mu_of_w(np.maximum(direction * w, 0.0))
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12 * np.max(np.abs(expected)))
    np.testing.assert_allclose(res["J1.a"][slide], tau / J1, rtol=1e-10)
    np.testing.assert_allclose(res["J2.a"][slide], -tau / J2, rtol=1e-10)
    p = J1 * res["J1.w"] + J2 * res["J2.w"]
    np.testing.assert_allclose(p, J1 * w1 + J2 * w2, rtol=1e-8)
    # the slip decays through the whole range to the lock, which holds (no external torque)
    assert np.max(np.abs(w)) > 0.95 * abs(w2 - w1) and np.min(np.abs(w)) < 0.05
    assert [e.to_mode for e in res.events] == [STUCK] and mode[-1] == STUCK
    return np.abs(w)


@pytest.mark.parametrize("w1, w2", [(0.0, 20.0), (20.0, 0.0)])
def test_sliding_torque_follows_the_stribeck_law_of_eq_15(w1, w2):
    """mu = mu_k + (mu_s - mu_k) exp(-(|w| / w_stb)^delta) (paper Eq. 15) with the multi-disk
    geometry of Eq. 14, cgeo = N 4 (Ro^3 - Ri^3) / (3 (Ro^2 - Ri^2)), in both slip directions."""
    mu_k, mu_s, w_stb, delta = 0.3, 0.5, 2.0, 1.5
    N, Ro, Ri = 2, 0.1, 0.06
    cgeo = N * 4.0 * (Ro ** 3 - Ri ** 3) / (3.0 * (Ro ** 2 - Ri ** 2))
    c = Clutch(mu_k=mu_k, mu_s=mu_s, w_stb=w_stb, delta=delta, n_disks=N, r_outer=Ro,
               r_inner=Ri, fn_max=500.0, peak=1.2)
    res = gearlib.simulate(_slipping_pair(c, w1, w2), 1.0, rtol=1e-10, atol=1e-12)

    def mu(w):
        return mu_k + (mu_s - mu_k) * np.exp(-(w / w_stb) ** delta)

    w = _check_sliding(res, cgeo, mu, w1=w1, w2=w2)
    # the samples span the Stribeck drop and the kinetic plateau
    assert np.sum(w < w_stb) > 20 and np.sum(w > 4 * w_stb) > 20
    # the stuck capacity: peak mu(0) cgeo fn
    np.testing.assert_allclose(res["c.tau0_max"], 1.2 * mu_s * cgeo * res["c.fn"], rtol=1e-13)


def test_sliding_torque_follows_the_mu_table_interpolation():
    """``mu_table``: linear between the knots, the last value held beyond the table (the slip
    starts at 20 rad/s, past the last knot at 10 rad/s)."""
    table = [(0.0, 0.55), (1.0, 0.5), (4.0, 0.38), (10.0, 0.3)]
    ws, ms = np.array(table).T
    c = Clutch(mu_k=0.3, mu_table=table, cgeo=0.2, fn_max=500.0)
    res = gearlib.simulate(_slipping_pair(c), 1.0, rtol=1e-10, atol=1e-12)
    w = _check_sliding(res, 0.2, lambda x: np.interp(x, ws, ms))
    for lo, hi in [(0.0, 1.0), (1.0, 4.0), (4.0, 10.0), (10.0, 30.0)]:   # every segment sampled
        assert np.sum((w > lo) & (w < hi)) >= 5, (lo, hi)
    np.testing.assert_allclose(res["c.tau0_max"], 0.55 * 0.2 * res["c.fn"], rtol=1e-13)


# ---- Zeno behaviour ------------------------------------------------------------------------------
class LogPeriodicTorque(gearlib.Component):
    """y = A sin(k ln(t_acc - t)): oscillations whose period shrinks geometrically (by exp(-pi/k)
    per half period) towards t_acc, a finite accumulation point."""

    y = gearlib.RealOutput("N.m", "torque")
    amplitude = gearlib.Parameter(1.0, "N.m", "amplitude")
    t_acc = gearlib.Parameter(1.0, "s", "accumulation time")
    k = gearlib.Parameter(1.0, "1", "log-frequency")

    def equations(self):
        import casadi as ca
        s = ca.fmax(self.t_acc - gearlib.time, 1e-300)
        return [self.y == self.amplitude * ca.sin(self.k * ca.log(s))]


ZENO = dict(A=1.5, t_acc=0.5, k=4.0, cap=1.0)  # capacity peak mu cgeo fn = 1 * 0.5 * 1 * 2


def _zeno_model():
    m = Model("zeno")
    m.src = LogPeriodicTorque(amplitude=ZENO["A"], t_acc=ZENO["t_acc"], k=ZENO["k"])
    m.torque = Torque()
    m.J = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.brake = Brake(mu_k=0.5, cgeo=1.0, fn_max=2.0, w_nominal=1e-3)
    m.f = Constant(k=1.0)
    m.connect(m.src.y, m.torque.tau)
    m.connect(m.torque.flange, m.J.flange_a)
    m.connect(m.J.flange_b, m.brake.flange_a)
    m.connect(m.f.y, m.brake.f_normalized)
    return m


def test_zeno_accumulation_is_an_error_naming_the_brake_and_raised_quickly():
    """A brake holding an inertia against a torque of amplitude 1.5 x its capacity whose period
    shrinks geometrically towards t_acc = 0.5 s: each half period the brake breaks away (where
    |torque| reaches the capacity), slides and locks again, ever faster, infinitely many switches
    before t_acc. With a Zeno budget of 20 switches in 1 ms the run stops just before t_acc with
    an EventBudgetError naming the brake, after little work: at most 10 integrator calls per
    switch it made (locating each event and trying its modes; measured on 2026-12-22: 182 calls
    for 36 switches), counted by the simulator, not timed."""
    A, t_acc, k, cap = ZENO["A"], ZENO["t_acc"], ZENO["k"], ZENO["cap"]
    sim = gearlib.Simulator(_zeno_model(), zeno_window=1e-3, zeno_count=20, zeno_cycles=0)
    # the same budget is not exceeded while the switches are still slow
    early = sim.run(0.45)
    assert early.complete and 4 <= len(early.events) < 20
    calls = sim.stats["integrator_calls"]
    with pytest.raises(EventBudgetError, match=r"Zeno behaviour: 21 mode switches within 0.001 s "
                                               r"before t = .* the last of brake") as info:
        sim.run(0.6)
    err = info.value
    assert sim.stats["integrator_calls"] - calls <= 10 * len(err.result.events)
    assert "brake" in str(err) and err.time < t_acc and t_acc - err.time < 1e-3
    res = err.result
    assert res is not None and not res.complete and res.t_end <= err.time + 1e-12
    ev = res.events
    assert all(e.component == "brake" for e in ev)
    # stuck -> slide -> stuck, alternating direction with the torque
    assert [(e.from_mode, e.to_mode) for e in ev[:8]] == \
        [(STUCK, FORWARD), (FORWARD, STUCK), (STUCK, BACKWARD), (BACKWARD, STUCK)] * 2
    breakaway = [e for e in ev if e.from_mode == STUCK]
    assert len(breakaway) >= 10
    # each breakaway where |A sin(k ln s)| reaches the capacity, in the torque's direction ...
    s = np.array([t_acc - e.time for e in breakaway])
    phase = k * np.log(s)
    np.testing.assert_allclose(np.abs(A * np.sin(phase)), cap, rtol=1e-7)
    assert all(np.sign(np.sin(p)) == e.to_mode for p, e in zip(phase, breakaway, strict=True))
    # ... one half period apart: the time to t_acc shrinks by exp(-pi/k) per breakaway
    np.testing.assert_allclose(s[1:] / s[:-1], math.exp(-math.pi / k), rtol=1e-5)
    # the brake really holds between the slips
    stuck = res["brake.mode"] == STUCK
    assert np.all(res["J.w"][stuck] == 0.0)


def test_zeno_accumulation_is_an_error_with_the_default_options():
    """With the defaults, the geometric accumulation is recognised from the shrinking stick-slip
    cycles (exp(-pi/k) = 0.456 per cycle) and reported with its extrapolated accumulation time."""
    t_acc = ZENO["t_acc"]
    sim = gearlib.Simulator(_zeno_model())
    with pytest.raises(EventBudgetError, match=r"Zeno behaviour: the stick-slip cycles of brake "
                                               r"shrink 12 times in a row \(by a factor 0.456") as info:
        sim.run(0.6)
    err = info.value
    assert err.time < t_acc
    t_pred = float(str(err).split("accumulate towards t = ")[1].split(" s")[0])
    assert abs(t_pred - t_acc) < 1e-4 * (t_acc - err.time)
    assert not err.result.complete and len(err.result.events) == 12 + 4


# ---- lazy, cached mode DAEs ----------------------------------------------------------------------
def test_mode_daes_are_built_lazily_and_reused():
    """CoupledClutches has 3 friction elements (4^3 = 64 combinations). Nothing is built before
    a run; a run builds the DAEs of the combinations it visits (and of the candidates its mode
    search rejects, without their ODE functions or integrators); a second run builds nothing
    and reuses the same objects."""
    sim = gearlib.Simulator(coupled_clutches())
    mm = sim.modes
    assert mm.built == {}
    res = sim.run(1.5)
    names = [e.name for e in mm.elements]
    visited = {tuple(int(v) for v in row) for row in np.column_stack([res[n + ".mode"] for n in names])}
    built = mm.built
    assert len(visited) >= 5 and visited <= set(built) and len(built) < 4 ** 3 // 2
    # integrators and ODE functions only for the combinations integrated
    assert {key[0] for key in sim._integrators} == visited
    for combo, dae in built.items():
        assert ("ode" in dae._fns) == (combo in visited), combo
    n_int = sim.stats["integrators_built"]
    objs = {combo: (dae, dict(dae._fns)) for combo, dae in built.items()}
    integrators = dict(sim._integrators)

    res2 = sim.run(1.5)
    assert set(mm.built) == set(built)
    assert sim.stats["integrators_built"] == n_int
    assert all(sim._integrators[k] is F for k, F in integrators.items())
    assert set(sim._integrators) == set(integrators)
    for combo, (dae, fns) in objs.items():
        assert mm.dae(combo) is dae and mm.built[combo] is dae
        assert dae._fns == fns and all(dae.fn(k) is f for k, f in fns.items())
    # same run, same answer
    np.testing.assert_array_equal(res2.time, res.time)
    np.testing.assert_array_equal(res2["J1.w"], res["J1.w"])
    assert res2.events == res.events


# ---- many elements switching at one instant --------------------------------------------------
def _clutch_chain(n, engage=0.05):
    """Inertias J0..Jn (1 kg m2) at 10, 0, 10, 0, ... rad/s, joined by clutches c0..c(n-1)
    (5 N m sliding) whose normal force steps on at ``engage``."""
    m = Model("clutch_chain")
    m.f = Step(start_time=engage)
    for i in range(n + 1):
        setattr(m, f"J{i}", Inertia(J=1.0, phi0=0.0, w0=10.0 if i % 2 == 0 else 0.0))
    for i in range(n):
        setattr(m, f"c{i}", Clutch(mu_k=0.5, cgeo=1.0, fn_max=10.0))
        m.connect(getattr(m, f"J{i}").flange_b, getattr(m, f"c{i}").flange_a)
        m.connect(getattr(m, f"c{i}").flange_b, getattr(m, f"J{i + 1}").flange_a)
        m.connect(m.f.y, getattr(m, f"c{i}").f_normalized)
    return m


def test_twenty_clutches_engaging_at_one_instant():
    """All 20 clutches of the chain engage at 0.05 s, each with 10 rad/s of slip: each slides
    in its slip's direction (w_rel = w_(i+1) - w_i: backward, forward, ...), found by the mode
    search's fixed-point iteration (gearlib.modesearch; one element changed at a time, the
    search gave up at 5 clutches after 301 combinations). Nothing external acts: the momentum
    sum J w stays 110 kg m2/s."""
    res = gearlib.Simulator(_clutch_chain(20), rtol=1e-10, atol=1e-12).run(0.06)
    switched = [(e.component, e.from_mode, e.to_mode) for e in res.events]
    assert switched == [(f"c{i}", FREE, BACKWARD if i % 2 == 0 else FORWARD) for i in range(20)]
    assert {e.time for e in res.events} == {0.05}
    momentum = sum(res[f"J{i}.w"] for i in range(21))
    np.testing.assert_allclose(momentum, 110.0, rtol=1e-9)


def test_a_chain_of_clutches_locks_at_the_momentum_average():
    """Five clutches engaging at once slide, then lock pairwise until all six inertias turn
    together at the average of their start speeds, (3 x 10 rad/s) / 6 = 5 rad/s (momentum is
    conserved, the slip energy dissipated)."""
    res = gearlib.Simulator(_clutch_chain(5), rtol=1e-10, atol=1e-12).run(2.0)
    assert all(res[f"c{i}.mode"][-1] == STUCK for i in range(5))
    for i in range(6):
        assert res.final(f"J{i}.w") == pytest.approx(5.0, rel=1e-8)


def test_many_brakes_holding_their_inertias_start_stuck():
    """Eight brakes, each holding an inertia at rest: every brake starts stuck (the start search
    tries free first, as its start order says; it gave up with 5 such brakes)."""
    m = Model("brakes")
    m.f = Constant(k=1.0)
    for i in range(8):
        setattr(m, f"J{i}", Inertia(J=1.0, phi0=0.0, w0=0.0))
        setattr(m, f"b{i}", Brake(mu_k=0.5, cgeo=1.0, fn_max=10.0))
        m.connect(getattr(m, f"J{i}").flange_b, getattr(m, f"b{i}").flange_a)
        m.connect(m.f.y, getattr(m, f"b{i}").f_normalized)
    res = gearlib.simulate(m, 0.1)
    assert not res.events
    assert all(np.all(res[f"b{i}.mode"] == STUCK) and np.all(res[f"J{i}.w"] == 0.0) for i in range(8))


@pytest.mark.parametrize("kind", ["clutch", "brake"])
def test_a_released_element_is_free_when_its_force_comes_to_rest_at_zero(kind):
    """MSL's ``free = fn <= 0``: a release ramp that ends at fn = 0 (t = 1 s) and stays there
    frees the element at that instant, though its sides still turn; from then on it transmits
    nothing, so the speeds stay constant. The slip before is the closed form of Coulomb friction
    with the ramp's force: dw1/dt = -mu cgeo fn(t) / J (each inertia, opposite for the clutch)."""
    from gearlib.components.blocks import TimeTable
    m = gearlib.Model("release")
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=10.0)
    m.cmd = TimeTable(times=[0.0, 0.5, 1.0], values=[1.0, 1.0, 0.0])
    if kind == "clutch":
        m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
        m.c = Clutch(mu_k=0.1, cgeo=0.1, fn_max=10.0)
        m.connect(m.J1.flange_b, m.c.flange_a)
        m.connect(m.c.flange_b, m.J2.flange_a)
    else:
        m.c = Brake(mu_k=0.1, cgeo=0.1, fn_max=10.0)
        m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.cmd.y, m.c.f_normalized)
    res = gearlib.Simulator(m, rtol=1e-10, atol=1e-12).run(2.0)
    assert [(e.time, e.to_mode) for e in res.events] == [(1.0, FREE)]
    after = res.time > 1.0
    assert np.all(res["c.mode"][after] == FREE) and np.all(res["c.tau"][after] == 0.0)
    # impulse of the friction torque 0.1 N.m over [0, 0.5] plus the ramp's half over [0.5, 1]
    w1_end = 10.0 - 0.1 * (0.5 + 0.25)
    np.testing.assert_allclose(res["J1.w"][after], w1_end, rtol=1e-9)

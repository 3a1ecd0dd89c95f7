"""Planetary gear sets and gears on moving supports: rigid relations among three or more states,
eliminated exactly (``IdealPlanetary``, ``IdealGear(use_support=True)``), in every mode of the
brakes and clutches on their members.

Closed forms: a planetary set with inertias on all three members is a linear system in two
coordinates. With ``q = (phi_sun, phi_ring)`` and Willis' relation ``phi_carrier = (phi_sun +
ratio phi_ring) / (1 + ratio)``, ``n = (1, ratio) / (1 + ratio)`` (``w_carrier = n . w``), the
kinetic energy gives the mass matrix ``M = diag(J_s, J_r) + J_c n n^T``; a torque ``T`` on the
sun and a damper ``d`` from the carrier to ground give ``M w' = (T, 0) - d n n^T w``, solved
here by the matrix exponential. Tolerances: IDAS at rtol 1e-10; the bounds are 1e-7 relative,
a thousand times the integration error and far below what a wrong ratio or mass matrix gives.
"""
import numpy as np
import pytest
from scipy.linalg import expm

import gearlib
from gearlib.components.blocks import Step
from gearlib.components.friction import BACKWARD, STUCK, Brake, Clutch
from gearlib.components.rotational import (ConstantTorque, Damper, Fixed, IdealGear,
                                           IdealPlanetary, Inertia)
from gearlib.errors import ModelError
from gearlib.sensitivity import Sensitivity, at
from energy import audit  # tests/energy.py

RTOL, ATOL = 1e-10, 1e-12
JS, JC, JR = 0.01, 0.05, 0.1     # kg.m2: sun, carrier, ring
RATIO, T, D = 2.0, 10.0, 0.5     # ring/sun teeth, N.m on the sun, N.m.s/rad carrier damper


def planetary(brake=False, clutch=False, ratio=RATIO, **starts):
    """Sun driven by ``T``, a damper from the carrier to ground, inertias on all members;
    optionally a brake on the ring and a clutch from the sun to the carrier, both applied at
    0.2 s. ``starts``: ``sun_w0=...`` etc."""
    m = gearlib.Model("planetary")
    m.sun = Inertia(J=JS, phi0=0.0, w0=starts.get("sun_w0", 0.0))
    m.carrier = Inertia(J=JC, phi0=0.0, w0=starts.get("carrier_w0", 0.0))
    m.ring = Inertia(J=JR, **({"w0": starts["ring_w0"]} if "ring_w0" in starts else {}))
    m.pg = IdealPlanetary(ratio=ratio)
    m.drive = ConstantTorque(tau_constant=T)
    m.load = Damper(d=D)
    m.fix = Fixed()
    m.connect(m.drive.flange, m.sun.flange_a)
    m.connect(m.sun.flange_b, m.pg.sun)
    m.connect(m.pg.carrier, m.carrier.flange_a)
    m.connect(m.pg.ring, m.ring.flange_a)
    m.connect(m.carrier.flange_b, m.load.flange_a)
    m.connect(m.load.flange_b, m.fix.flange)
    if brake or clutch:
        m.pedal = Step(start_time=0.2)
    if brake:
        m.brake = Brake(mu_k=0.3, cgeo=0.1, fn_max=1000.0)
        m.connect(m.ring.flange_b, m.brake.flange_a)
        m.connect(m.pedal.y, m.brake.f_normalized)
    if clutch:
        m.clutch = Clutch(mu_k=0.3, cgeo=0.1, fn_max=3000.0)
        m.connect(m.sun.flange_a, m.clutch.flange_a)
        m.connect(m.clutch.flange_b, m.carrier.flange_b)
        m.connect(m.pedal.y, m.clutch.f_normalized)
    return m


def closed_form(t, w0, ratio=RATIO):
    """``(w_sun, w_ring)`` at the times ``t`` from ``w0`` (module docstring)."""
    n = np.array([1.0, ratio]) / (1 + ratio)
    M = np.diag([JS, JR]) + JC * np.outer(n, n)
    Minv = np.linalg.inv(M)
    A = np.zeros((3, 3))  # augmented with the constant forcing
    A[:2, :2] = -D * Minv @ np.outer(n, n)
    A[:2, 2] = Minv @ np.array([T, 0.0])
    y0 = np.array([*w0, 1.0])
    return np.array([expm(A * tk) @ y0 for tk in t])[:, :2]


def test_planetary_motion_matches_the_closed_form():
    res = gearlib.simulate(planetary(sun_w0=20.0), 1.0, rtol=RTOL, atol=ATOL)
    ws, wc, wr = res["sun.w"], res["carrier.w"], res["ring.w"]
    # the start: sun and carrier speeds fixed, the ring's follows from Willis' relation
    assert wr[0] == pytest.approx(-20.0 / RATIO, rel=1e-12)
    ref = closed_form(res.time, (20.0, -20.0 / RATIO))
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(ws - ref[:, 0])) <= 1e-7 * scale
    assert np.max(np.abs(wr - ref[:, 1])) <= 1e-7 * scale
    assert np.max(np.abs((1 + RATIO) * wc - ws - RATIO * wr)) <= 1e-12 * scale
    # Willis' torque ratios at the members, reduced through the inertias' accelerations
    tau_s = T - JS * res["sun.a"]
    np.testing.assert_allclose(-JR * res["ring.a"], RATIO * tau_s, rtol=1e-7, atol=1e-9 * T)


def test_a_brake_on_the_ring_locks_it_and_the_set_becomes_a_reduction():
    """The ring starts backwards (Willis: ``w_r = -w_s / ratio`` with the carrier at rest), the
    brake stops it and locks; then ``w_sun / w_carrier = 1 + ratio`` and the energy audit
    closes across both switches."""
    sim = gearlib.Simulator(planetary(brake=True, sun_w0=50.0), rtol=RTOL, atol=ATOL,
                            energy=True)
    res = sim.run(2.0)
    assert [(e.component, e.to_mode) for e in res.events] == [("brake", BACKWARD),
                                                               ("brake", STUCK)]
    t_lock = res.events[1].time
    after = res.time > t_lock + 1e-6
    ws, wc, wr = res["sun.w"][after], res["carrier.w"][after], res["ring.w"][after]
    assert np.max(np.abs(wr)) <= 1e-9 * np.max(np.abs(ws))
    np.testing.assert_allclose(ws, (1 + RATIO) * wc, rtol=1e-9)
    residual, scale = audit(res)
    assert residual <= 1e-6 * scale
    # in the locked reduction the speeds follow one inertia J_s + J_c / (1+r)^2 ... reflected
    # to the sun: J_e w_s' = T - d w_s / (1 + r)^2
    Je = JS + JC / (1 + RATIO) ** 2
    de = D / (1 + RATIO) ** 2
    t = res.time[after] - res.time[after][0]
    w_inf = T / de
    ref = w_inf + (ws[0] - w_inf) * np.exp(-de * t / Je)
    assert np.max(np.abs(ws - ref)) <= 1e-7 * np.max(np.abs(ws))


def test_a_clutch_locking_sun_to_carrier_turns_the_set_as_one_block():
    res = gearlib.simulate(planetary(clutch=True, sun_w0=30.0), 2.0, rtol=RTOL, atol=ATOL)
    assert res.events[-1].component == "clutch" and res.events[-1].to_mode == STUCK
    after = res.time > res.events[-1].time + 1e-6
    ws, wc, wr = (res[f"{k}.w"][after] for k in ("sun", "carrier", "ring"))
    np.testing.assert_allclose(wc, ws, rtol=1e-9)
    np.testing.assert_allclose(wr, ws, rtol=1e-9)
    # one body J_s + J_c + J_r driven by T against the damper
    J = JS + JC + JR
    t = res.time[after] - res.time[after][0]
    ref = T / D + (ws[0] - T / D) * np.exp(-D * t / J)
    assert np.max(np.abs(ws - ref)) <= 1e-7 * np.max(np.abs(ws))


def test_planetary_derivatives_through_the_brake_lock_match_differences():
    sim = gearlib.Simulator(planetary(brake=True, sun_w0=50.0), rtol=RTOL, atol=ATOL)
    base = {"sun.w0": 50.0, "carrier.w0": 0.0, "pg.ratio": RATIO, "brake.mu_k": 0.3,
            "ring.J": JR}
    res = sim.run(1.0, tape=True)
    outs = [at("carrier.w", 0.8), at("ring.phi", 0.3)]
    fd = {}
    for p, v in base.items():
        h = 1e-6 * max(1.0, abs(v))
        vals = []
        for s in (1, -1):
            r = sim.run(1.0, params={p: v + s * h})
            vals.append(np.array([np.interp(0.8, r.time, r["carrier.w"]),
                                  np.interp(0.3, r.time, r["ring.phi"])]))
        fd[p] = (vals[0] - vals[1]) / (2 * h)
    for mode in ("forward", "adjoint"):
        out = Sensitivity(sim, res, outs, list(base)).run(mode)
        for k, o in enumerate(outs):
            for p in base:
                d = out[o.name]["d"][p]
                assert d == pytest.approx(fd[p][k], rel=1e-5, abs=1e-6), (mode, o.name, p)


def test_a_start_speed_reaches_the_state_through_the_gear_ratio():
    """A free gear pair: the load's start speed is fixed, the state sits on the motor, ``w_m =
    ratio w_load0`` for all t, so ``d w_m / d ratio = w_load0`` and ``d w_m / d w_load0 =
    ratio`` (the ratio's share was dropped before the start map included the coefficients)."""
    m = gearlib.Model("pair")
    m.motor = Inertia(J=1.0)
    m.gear = IdealGear(ratio=3.0)
    m.load = Inertia(J=2.0, phi0=0.0, w0=5.0)
    m.connect(m.motor.flange_b, m.gear.flange_a)
    m.connect(m.gear.flange_b, m.load.flange_a)
    sim = gearlib.Simulator(m, rtol=RTOL, atol=ATOL)
    res = sim.run(1.0, tape=True)
    for mode in ("forward", "adjoint"):
        d = Sensitivity(sim, res, [at("motor.w", 0.5)], ["gear.ratio", "load.w0"]).run(mode)
        assert d["motor.w@0.5"]["d"]["gear.ratio"] == pytest.approx(5.0, rel=1e-9)
        assert d["motor.w@0.5"]["d"]["load.w0"] == pytest.approx(3.0, rel=1e-9)


def test_fixed_start_speeds_that_break_willis_relation_are_named():
    m = planetary(sun_w0=10.0, carrier_w0=2.0, ring_w0=7.0)  # (1+2) 2 != 10 + 2 * 7
    with pytest.raises(ModelError, match=r"fixed start values conflict.*sun\.w = 10.*"
                                         r"carrier\.w = 2.*ring\.w = 7"):
        gearlib.simulate(m, 0.1)
    ok = planetary(sun_w0=10.0, carrier_w0=2.0, ring_w0=-2.0)  # consistent: 6 = 10 - 4
    res = gearlib.simulate(ok, 0.1)
    assert res["ring.w"][0] == pytest.approx(-2.0, rel=1e-12)

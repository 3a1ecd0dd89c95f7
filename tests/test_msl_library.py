"""The MSL Rotational components beyond clutches and brakes: closed forms, and the MSL examples
against their regression references (``../shared/reference/msl/<Example>``; skipped without
them). The MSL comparison: each compared signal inside the tube of 2e-3 relative to max(1,
range), the criterion MSL's own regression tests use; the Dymola references are themselves
accurate to ~2e-4 of a range (DASSL at tolerance 1e-6), so the tube is not tightened."""
import os
import sys

import numpy as np
import pytest

import gearlib
from gearlib.components.backlash import BACKWARD_CONTACT, GAP, ElastoBacklash
from gearlib.components.blocks import Pulse, Ramp, Sine, Step
from gearlib.components.friction import FORWARD, STUCK, BearingFriction, OneWayClutch
from gearlib.components.lossy_gear import Gearbox, LossyGear
from gearlib.components.sources import TorqueStep
from gearlib.components.translational import (IdealRollingWheel, Mass,
                                              QuadraticSpeedDependentForce)
from gearlib.components.rotational import (ConstantTorque, Damper, Disc, Fixed, IdealGear,
                                           Inertia, Spring, SpringDamper, Torque)

sys.path.insert(0, os.path.dirname(__file__))  # tests/reference.py
import reference  # noqa: E402
from energy import audit  # noqa: E402  (tests/energy.py)

RTOL, ATOL = 1e-10, 1e-12


def msl_reference(name):
    """The MSL example's reference result, the value after each event kept."""
    ref = np.genfromtxt(reference.require(f"msl/{name}/{name}.csv"), delimiter=",", names=True)
    keep = np.r_[np.diff(ref["time"]) > 0, True]  # events are stored twice: keep the value after
    return ref[keep]


def assert_in_msl_tube(res, ref, signals):
    """Each of ``signals`` ({gearlib name: reference column}) inside 2e-3 max(1, range)."""
    for name, col in signals.items():
        ours = np.array([res.at(name, t) for t in ref["time"]])
        tube = 2e-3 * max(1.0, np.ptp(ref[col]))
        err = np.max(np.abs(ours - ref[col]))
        assert err < tube, f"{name}: {err:.3g} outside the MSL tube {tube:.3g}"


# ---- OneWayClutch ----------------------------------------------------------------------------
def msl_one_way_clutch():
    """MSL Rotational.Examples.OneWayClutch: a sine torque on inertiaIn (w0 = -0.5 rad/s), the
    one-way clutch (peak 25, fn_max 3, mu 0.5, cgeo 1) engaged by a pulse (period 1.3 s, from
    0.3 s), inertiaOut at rest."""
    m = gearlib.Model("OneWayClutch")
    m.inertiaIn = Inertia(J=1.0, phi0=0.0, w0=-0.5)
    m.inertiaOut = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.oneWayClutch = OneWayClutch(mu_k=0.5, peak=25.0, cgeo=1.0, fn_max=3.0)
    m.torque = Torque()
    m.signalTorque = Sine(amplitude=10.0, f=3.0)
    m.connect(m.torque.flange, m.inertiaIn.flange_a)
    m.connect(m.signalTorque.y, m.torque.tau)
    m.connect(m.inertiaIn.flange_b, m.oneWayClutch.flange_a)
    m.connect(m.oneWayClutch.flange_b, m.inertiaOut.flange_a)
    m.signalEngagement = Pulse(amplitude=1.0, width=50.0, period=1.3, start_time=0.3)
    m.connect(m.signalEngagement.y, m.oneWayClutch.f_normalized)
    return m


def test_msl_one_way_clutch_within_the_msl_tube():
    ref = msl_reference("OneWayClutch")
    res = gearlib.Simulator(msl_one_way_clutch(), rtol=RTOL, atol=ATOL).run(2.0)
    assert_in_msl_tube(res, ref, {"inertiaIn.phi": "inertiaInphi", "inertiaIn.w": "inertiaInw",
                                  "oneWayClutch.w_rel": "oneWayClutchw_rel"})
    assert np.min(res["oneWayClutch.w_rel"]) >= -1e-9  # the freewheel never slips backwards


def test_freewheel_locks_under_drive_and_overruns_when_the_drive_reverses():
    """Released clutch (fn = 0): a torque T on the input accelerates both inertias together
    (the freewheel locks at once, the input pushing the output): a = T / (J1 + J2); after the
    torque reverses at t_r the output overruns at its speed then, w2 = T t_r / (J1 + J2), and
    the input decelerates at -T / J1. Exact in both phases; the freewheel dissipates nothing."""
    J1, J2, T, t_r = 0.5, 1.5, 4.0, 1.0
    m = gearlib.Model("freewheel")
    m.J1 = Inertia(J=J1, phi0=0.0, w0=0.0)
    m.J2 = Inertia(J=J2, phi0=0.0, w0=0.0)
    m.fw = OneWayClutch(mu_k=0.3, cgeo=0.1, fn_max=100.0)
    m.off = Step(height=0.0)
    m.src = Torque()
    m.tq = Step(height=-2 * T, offset=T, start_time=t_r)
    m.connect(m.src.flange, m.J1.flange_a)
    m.connect(m.tq.y, m.src.tau)
    m.connect(m.J1.flange_b, m.fw.flange_a)   # w_rel = w2 - w1 >= 0: the output may run ahead
    m.connect(m.fw.flange_b, m.J2.flange_a)
    m.connect(m.off.y, m.fw.f_normalized)
    sim = gearlib.Simulator(m, rtol=RTOL, atol=ATOL, energy=True)
    res = sim.run(2.0)
    t = res.time
    w1, w2 = res["J1.w"], res["J2.w"]
    before, after = t < t_r - 1e-9, t > t_r + 1e-9
    np.testing.assert_allclose(w1[before], T * t[before] / (J1 + J2), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(w2[before], w1[before], rtol=1e-9, atol=1e-12)
    w_r = T * t_r / (J1 + J2)
    assert [(e.time, e.to_mode) for e in res.events if e.component == "fw"][-1] == \
        pytest.approx((t_r, FORWARD))
    np.testing.assert_allclose(w2[after], w_r, rtol=1e-9)   # overruns at constant speed
    np.testing.assert_allclose(w1[after], w_r - T * (t[after] - t_r) / J1, rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(res["energy.dissipated"])) <= 1e-9 * T * w_r * t_r
    assert res["fw.mode"][0] == STUCK


def test_one_way_clutch_never_starts_backwards():
    """Start values with w_rel < 0 are physically impossible for a freewheel: an error."""
    m = gearlib.Model("backwards")
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.fw = OneWayClutch(mu_k=0.3, cgeo=0.1, fn_max=100.0)
    m.off = Step(height=0.0)
    m.drive = ConstantTorque(tau_constant=0.0)
    m.connect(m.drive.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.fw.flange_a)
    m.connect(m.fw.flange_b, m.J2.flange_a)
    m.connect(m.off.y, m.fw.f_normalized)
    with pytest.raises(gearlib.GearlibError, match=r"J1.w = 1 .* J2.w = 0 .*invariants fail.*"
                                                   r"fw: w_rel >= 0"):
        gearlib.simulate(m, 0.1)


# ---- ElastoBacklash --------------------------------------------------------------------------
def msl_backlash():
    """MSL Rotational.Examples.Backlash (without its ElastoBacklash2 branch, which MSL does not
    compare): inertias of 5 kg.m2 released at 90 degrees, one on a SpringDamper (c = 20e3, d =
    50) to ground, one on an ElastoBacklash with the same c, d and a backlash of 45 degrees."""
    m = gearlib.Model("Backlash")
    m.fixed1, m.fixed2 = Fixed(), Fixed()
    m.springDamper = SpringDamper(c=20e3, d=50.0)
    m.elastoBacklash = ElastoBacklash(c=20e3, d=50.0, b=np.pi / 4)
    m.inertia1 = Inertia(J=5.0, phi0=np.pi / 2, w0=0.0)
    m.inertia2 = Inertia(J=5.0, phi0=np.pi / 2, w0=0.0)
    m.connect(m.fixed1.flange, m.springDamper.flange_a)
    m.connect(m.springDamper.flange_b, m.inertia1.flange_a)
    m.connect(m.fixed2.flange, m.elastoBacklash.flange_a)
    m.connect(m.elastoBacklash.flange_b, m.inertia2.flange_a)
    return m


def test_msl_backlash_within_the_msl_tube():
    ref = msl_reference("Backlash")
    sim = gearlib.Simulator(msl_backlash(), rtol=RTOL, atol=ATOL, energy=True)
    res = sim.run(float(ref["time"][-1]))
    assert_in_msl_tube(res, ref, {"elastoBacklash.phi_rel": "elastoBacklashphi_rel",
                                  "elastoBacklash.w_rel": "elastoBacklashw_rel",
                                  "springDamper.phi_rel": "springDamperphi_rel",
                                  "springDamper.w_rel": "springDamperw_rel"})


def test_backlash_contact_onset_and_energy():
    """A mass released at rest at phi0 inside the contact (phi0 > b/2) swings as a damped
    oscillator about b/2 until it leaves contact at phi = b/2, exactly where the contact
    torque vanishes, then flies through the gap at constant speed: the contact onset on the
    other side is at t_leave + b / |w_leave|. The energy audit closes across the events."""
    J, c, b, phi0 = 2.0, 800.0, 0.4, 0.5
    m = gearlib.Model("gap")
    m.ground = Fixed()
    m.bl = ElastoBacklash(c=c, d=0.0, b=b)
    m.J = Inertia(J=J, phi0=phi0, w0=0.0)
    m.connect(m.ground.flange, m.bl.flange_a)
    m.connect(m.bl.flange_b, m.J.flange_a)
    res = gearlib.Simulator(m, rtol=RTOL, atol=ATOL, energy=True).run(1.0)
    ev = [(e.time, e.to_mode) for e in res.events if e.component == "bl"]
    omega = np.sqrt(c / J)
    t_leave = np.pi / (2 * omega)                 # quarter period: phi - b/2 reaches 0
    w_leave = -(phi0 - b / 2) * omega
    assert ev[0] == pytest.approx((t_leave, GAP), rel=1e-9)
    assert ev[1] == pytest.approx((t_leave + b / abs(w_leave), BACKWARD_CONTACT), rel=1e-9)
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    assert np.max(np.abs(E - E[0] - (S - D))) <= 1e-6 * np.max(np.abs(E))
    assert np.max(np.abs(D)) <= 1e-6 * np.max(np.abs(E))     # no damping: nothing dissipated


# ---- First: a gear and a torque source reacting on the housing -------------------------------
def test_msl_first_within_the_msl_tube():
    """MSL Rotational.Examples.First: a sine torque (10 N.m, 5 Hz) on a motor inertia (0.1),
    an IdealGear (ratio 10) and the torque source both with supports on the Fixed housing, a
    gearbox inertia (2) with a bearing damper (10) to the housing and a spring (1e4) to the
    load (2); the spring starts unstretched."""
    m = gearlib.Model("First")
    m.fixed = Fixed()
    m.torque = Torque(use_support=True)
    m.inertia1 = Inertia(J=0.1)
    m.idealGear = IdealGear(ratio=10.0, use_support=True)
    m.inertia2 = Inertia(J=2.0, phi0=0.0, w0=0.0)
    m.spring = Spring(c=1e4)
    m.inertia3 = Inertia(J=2.0, w0=0.0)
    m.damper = Damper(d=10.0)
    m.sine = Sine(amplitude=10.0, f=5.0)
    m.connect(m.inertia1.flange_b, m.idealGear.flange_a)
    m.connect(m.idealGear.flange_b, m.inertia2.flange_a)
    m.connect(m.inertia2.flange_b, m.spring.flange_a)
    m.connect(m.spring.flange_b, m.inertia3.flange_a)
    m.connect(m.damper.flange_a, m.inertia2.flange_b)
    m.connect(m.damper.flange_b, m.fixed.flange)
    m.connect(m.sine.y, m.torque.tau)
    m.connect(m.torque.support, m.fixed.flange)
    m.connect(m.idealGear.support, m.fixed.flange)
    m.connect(m.torque.flange, m.inertia1.flange_a)
    ref = msl_reference("First")
    res = gearlib.Simulator(m, rtol=RTOL, atol=ATOL).run(1.0, initial_state={"spring.phi_rel": 0.0})
    assert_in_msl_tube(res, ref, {"damper.phi_rel": "damperphi_rel", "damper.w_rel": "damperw_rel",
                                  "inertia3.phi": "inertia3phi", "inertia3.w": "inertia3w"})


# ---- LossyGear and BearingFriction -----------------------------------------------------------
def lossy_gear_demo(bearing):
    """MSL LossyGearDemo1 (``bearing=False``) and LossyGearDemo2: a sine torque (10 N.m, 1 Hz)
    on Inertia1 (1), a LossyGear (ratio 2, efficiency 0.5 both ways) to Inertia2 (1.5) with a
    load ramp from -10 N.m (5 N.m over 2 s); Demo2 adds a BearingFriction (0.5 N.m at rest,
    1 N.m at 1 rad/s) between the source and Inertia1. All supports on the housing."""
    m = gearlib.Model("LossyGearDemo2" if bearing else "LossyGearDemo1")
    m.gear = LossyGear(ratio=2.0, loss_table=[(0, 0.5, 0.5, 0, 0)], use_support=True)
    m.Inertia1 = Inertia(J=1.0)
    m.Inertia2 = Inertia(J=1.5, phi0=0.0, w0=0.0)
    m.torque1, m.torque2 = Torque(use_support=True), Torque(use_support=True)
    m.DriveSine = Sine(amplitude=10.0, f=1.0)
    m.load = Ramp(height=5.0, duration=2.0, offset=-10.0)
    m.fixed = Fixed()
    m.connect(m.Inertia1.flange_b, m.gear.flange_a)
    m.connect(m.gear.flange_b, m.Inertia2.flange_a)
    m.connect(m.torque2.flange, m.Inertia2.flange_b)
    m.connect(m.DriveSine.y, m.torque1.tau)
    m.connect(m.load.y, m.torque2.tau)
    for port in (m.gear.support, m.torque1.support, m.torque2.support):
        m.connect(m.fixed.flange, port)
    if bearing:
        m.bearingFriction = BearingFriction(tau_pos=[(0, 0.5), (1, 1)], use_support=True)
        m.connect(m.Inertia1.flange_a, m.bearingFriction.flange_b)
        m.connect(m.bearingFriction.flange_a, m.torque1.flange)
        m.connect(m.fixed.flange, m.bearingFriction.support)
    else:
        m.connect(m.torque1.flange, m.Inertia1.flange_a)
    return m


def shaft_motion(t, modes):
    """``(time, direction)`` where the shaft's motion changes after the first sample: it rolls
    (+-1) where every element in ``modes`` (mode signals sampled at ``t``) rolls that way, else
    stands (0)."""
    m = np.array(modes, dtype=int)
    d = np.where(np.all(m == 1, axis=0), 1, np.where(np.all(m == -1, axis=0), -1, 0))
    return [(t[i + 1], int(d[i + 1])) for i in np.nonzero(np.diff(d))[0] if t[i + 1] > 1e-6]


@pytest.mark.parametrize("bearing", [False, True], ids=["LossyGearDemo1", "LossyGearDemo2"])
def test_msl_lossy_gear_demos_within_the_msl_tube(bearing):
    """The motion inside the MSL tube, the instants where the shaft starts and stops at the
    reference's within 1e-5 s (with the direction), and the energy audit closed to 1e-6 of the
    throughput. In Demo2 the bearing and the gear hold the shaft together for a while; there
    the split of the holding torque is not unique (MSL's note), and which of the two is marked
    as rolling (pinned at zero speed) depends on it, so the shaft's motion is compared: it
    rolls where both elements do."""
    name = "LossyGearDemo2" if bearing else "LossyGearDemo1"
    ref = msl_reference(name)
    sim = gearlib.Simulator(lossy_gear_demo(bearing), rtol=RTOL, atol=ATOL, energy=True)
    res = sim.run(0.5)
    assert_in_msl_tube(res, ref, {"Inertia2.phi": "Inertia2phi", "Inertia2.w": "Inertia2w"})
    elements = ["gear"] + (["bearingFriction"] if bearing else [])
    ours = shaft_motion(res.time, [res[f"{k}.mode"] for k in elements])
    theirs = shaft_motion(ref["time"], [ref[f"{k}mode"] for k in elements])
    assert [d for _, d in ours] == [d for _, d in theirs]
    for (t1, _), (t2, _) in zip(ours, theirs, strict=True):
        assert abs(t1 - t2) < 1e-5
    residual, scale = audit(res)
    assert residual <= 1e-6 * scale


@pytest.mark.parametrize("driving", ["a", "b"])
def test_lossy_gear_efficiency_in_both_power_directions(driving):
    """From rest, a constant torque through a gear of ratio i with efficiencies eta1 (flange_a
    driving) and eta2 (flange_b driving): driven at flange_a, the load accelerates at ``a_L = i
    eta1 T / (J_L + eta1 i^2 J_m)``; driven at the load, ``a_L = T / (J_L + i^2 J_m / eta2)``.
    The power leaving the gear is eta times the power entering it."""
    i, eta1, eta2, Jm, JL, T = 3.0, 0.9, 0.8, 0.2, 1.0, 5.0
    m = gearlib.Model("efficiency")
    m.motor = Inertia(J=Jm, phi0=0.0, w0=0.0)
    m.gear = LossyGear(ratio=i, loss_table=[(0, eta1, eta2, 0, 0)])
    m.load = Inertia(J=JL, phi0=0.0)
    m.src = ConstantTorque(tau_constant=T)
    m.connect(m.motor.flange_b, m.gear.flange_a)
    m.connect(m.gear.flange_b, m.load.flange_a)
    m.connect(m.src.flange, m.motor.flange_a if driving == "a" else m.load.flange_b)
    res = gearlib.Simulator(m, rtol=RTOL, atol=ATOL, energy=True).run(1.0)
    a_L = i * eta1 * T / (JL + eta1 * i ** 2 * Jm) if driving == "a" else T / (JL + i ** 2 * Jm / eta2)
    np.testing.assert_allclose(res["load.w"], a_L * res.time, rtol=1e-9, atol=1e-12)
    assert np.all(res["gear.mode"][1:] == FORWARD)
    w_a, w_b = res["motor.w"], res["load.w"]
    p_a = res["gear.flange_a.tau"] * w_a          # power into the gear at flange_a
    p_b = res["gear.flange_b.tau"] * w_b          # power into the gear at flange_b
    k = res.time > 0.1
    eta = -p_b[k] / p_a[k] if driving == "a" else -p_a[k] / p_b[k]
    np.testing.assert_allclose(eta, eta1 if driving == "a" else eta2, rtol=1e-9)


# ---- RollingWheel: rotational to translational -----------------------------------------------
def test_msl_rolling_wheel_within_the_msl_tube():
    """MSL Rotational.Examples.RollingWheel: a torque step (10 N.m at 0.1 s) on a wheel (J = 1,
    radius 1) rolling a mass (1 kg) against a quadratic speed-dependent force (-10 N at 5 m/s,
    opposing the motion): the equilibrium speed is 5 m/s."""
    m = gearlib.Model("RollingWheel")
    m.idealRollingWheel = IdealRollingWheel(radius=1.0)
    m.inertia = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.torqueStep = TorqueStep(step_torque=10.0, offset_torque=0.0, start_time=0.1)
    m.mass = Mass(m=1.0, L=0.0)
    m.drag = QuadraticSpeedDependentForce(f_nominal=-10.0, force_direction=False, v_nominal=5.0)
    m.connect(m.torqueStep.flange, m.inertia.flange_a)
    m.connect(m.inertia.flange_b, m.idealRollingWheel.flangeR)
    m.connect(m.idealRollingWheel.flangeT, m.mass.flange_a)
    m.connect(m.drag.flange, m.mass.flange_b)
    ref = msl_reference("RollingWheel")
    res = gearlib.Simulator(m, rtol=RTOL, atol=ATOL, energy=True).run(5.0)
    assert_in_msl_tube(res, ref, {"inertia.phi": "inertiaphi", "inertia.w": "inertiaw"})
    # closed form after the step: (J/r^2 + m) dv/dt = T/r - 10 (v/5)^2, v -> 5 tanh(...)
    t = res.time[res.time > 0.1] - 0.1
    k, M = 10.0 / 25.0, 1.0 + 1.0
    v_inf = np.sqrt(10.0 / k)
    v = v_inf * np.tanh(np.sqrt(10.0 * k) * t / M)
    np.testing.assert_allclose(res["mass.v"][res.time > 0.1], v, rtol=1e-7, atol=1e-9)


# ---- Disc and Gearbox ------------------------------------------------------------------------
def _gearbox_model(gearbox):
    """A sine torque on J1 -> ``gearbox`` -> a Disc turned by 0.1 rad -> J2 (started turned with
    it, so the spring starts unstretched)."""
    m = gearlib.Model("gearbox")
    m.J1 = Inertia(J=0.1, phi0=0.0, w0=0.0)
    m.gb = gearbox
    m.disc = Disc(delta_phi=0.1)
    m.J2 = Inertia(J=1.0, phi0=0.1)
    m.src = Torque()
    m.sine = Sine(amplitude=5.0, f=1.0)
    m.connect(m.sine.y, m.src.tau)
    m.connect(m.src.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.gb.flange_a)
    m.connect(m.gb.flange_b, m.disc.flange_a)
    m.connect(m.disc.flange_b, m.J2.flange_a)
    return m


def test_gearbox_without_losses_or_backlash_is_a_gear_and_a_spring():
    """Gearbox(ratio, c, d) with the ideal loss table and b = 0 moves exactly as an IdealGear
    followed by a SpringDamper (to 1e-9 of the speeds); the Disc keeps its offset exactly."""
    res = gearlib.Simulator(_gearbox_model(Gearbox(ratio=3.0, c=1e4, d=20.0)), rtol=RTOL,
                            atol=ATOL).run(2.0)
    m = gearlib.Model("reference")
    m.J1 = Inertia(J=0.1, phi0=0.0, w0=0.0)
    m.gear = IdealGear(ratio=3.0)
    m.spring = SpringDamper(c=1e4, d=20.0)
    m.disc = Disc(delta_phi=0.1)
    m.J2 = Inertia(J=1.0, phi0=0.1)
    m.src = Torque()
    m.sine = Sine(amplitude=5.0, f=1.0)
    m.connect(m.sine.y, m.src.tau)
    m.connect(m.src.flange, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.gear.flange_a)
    m.connect(m.gear.flange_b, m.spring.flange_a)
    m.connect(m.spring.flange_b, m.disc.flange_a)
    m.connect(m.disc.flange_b, m.J2.flange_a)
    ref = gearlib.Simulator(m, rtol=RTOL, atol=ATOL).run(2.0)
    for name in ("J1.w", "J2.w"):
        ours = np.array([res.at(name, t) for t in ref.time])
        np.testing.assert_allclose(ours, ref[name], rtol=0, atol=1e-9 * np.max(np.abs(ref[name])))
    np.testing.assert_allclose(res["disc.flange_b.phi"] - res["disc.flange_a.phi"], 0.1,
                               rtol=0, atol=1e-15)


def test_lossy_gearbox_with_backlash_through_driving_side_flips():
    """A lossy gear (efficiency 0.9 / 0.8) with a stiff backlash (c = 1e4, b = 0.02 rad) under
    a reversing sine torque: the driving side flips at every contact change, each flip a
    located event of the gear's driving-side elements (a kinked loss in the implicit equations
    stalled IDAS here, IDA_LINESEARCH_FAIL at 0.083 s); the energy audit closes to 1e-6 of the
    throughput across all of them."""
    gb = Gearbox(ratio=3.0, c=1e4, d=20.0, b=0.02, loss_table=[(0, 0.9, 0.8, 0, 0)])
    res = gearlib.Simulator(_gearbox_model(gb), rtol=RTOL, atol=ATOL, energy=True).run(2.0)
    assert res.complete
    flips = [e for e in res.events if e.component.startswith("gb.lossy_gear.drive")]
    contacts = [e for e in res.events if e.component == "gb.elasto_backlash"]
    assert len(flips) >= 4 and len(contacts) >= 4
    residual, scale = audit(res)
    assert residual <= 1e-6 * scale
    assert np.all(np.diff(res["energy.dissipated"]) >= -1e-6 * scale)


def sim_tol(nominal):
    """The event tolerance of an invariant of size ``nominal`` (Simulator's default)."""
    import inspect
    return inspect.signature(gearlib.Simulator).parameters["event_tol"].default * nominal


def test_elasto_backlash2_torque_jumps_by_the_damping_at_contact():
    """A mass flying at w0 through the gap of an ElastoBacklash2 (c, d) hits the far side at
    t = (b/2 - phi0) / w0; there its torque jumps from 0 to d w0 (ElastoBacklash's stays
    continuous: min(tau_c, tau_d) = 0 at the contact); the energy audit closes."""
    from gearlib.components.backlash import ElastoBacklash2
    J, c, d, b, w0 = 1.0, 500.0, 5.0, 0.2, 2.0
    for cls, jump in ((ElastoBacklash2, d * w0), (ElastoBacklash, 0.0)):
        m = gearlib.Model("hit")
        m.ground = Fixed()
        m.bl = cls(c=c, d=d, b=b)
        m.J = Inertia(J=J, phi0=0.0, w0=w0)
        m.connect(m.ground.flange, m.bl.flange_a)
        m.connect(m.bl.flange_b, m.J.flange_a)
        res = gearlib.Simulator(m, rtol=RTOL, atol=ATOL, energy=True).run(0.2)
        t_hit = (b / 2) / w0
        hit = next(e for e in res.events if e.to_mode == 1)
        assert hit.time == pytest.approx(t_hit, rel=1e-9)
        # the sample after the switch; the contact is located within 3 event tolerances of
        # phi_diff = b/2, where the spring adds at most 2 c 3 tol (ElastoBacklash: tau_c +
        # min(tau_c, tau_d) = 2 tau_c)
        tau_after = res["bl.tau"][np.nonzero(res.time == hit.time)[0][-1]]
        assert tau_after == pytest.approx(jump, abs=2 * c * 3 * sim_tol(b / 2))
        E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
        assert np.max(np.abs(E - E[0] - (S - D))) <= 1e-6 * np.max(np.abs(E))

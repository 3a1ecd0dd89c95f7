"""Examples of the Modelica Standard Library, Rotational package, rebuilt with gearlib.

- ``coupled_clutches``: Modelica.Mechanics.Rotational.Examples.CoupledClutches (MSL 4.0): four
  inertias coupled by three clutches that engage and release; the reference result (Dymola,
  DASSL 1e-6) is in ``shared/reference/msl/CoupledClutches`` beside the repository
  (``../shared/reference/...`` from its root; ``tests/reference.py`` finds it).
- ``friction``: Modelica.Mechanics.Rotational.Examples.Friction: a drive with a clutch and a brake.

Column names follow MSL (``J1.w``, ``clutch1.w_rel``, ``clutch1.mode``).
"""
from __future__ import annotations

import math
from itertools import pairwise

from gearlib import Model
from gearlib.components.blocks import Constant, Product, Sine, Step
from gearlib.components.friction import Brake, Clutch
from gearlib.components.rotational import Fixed, Inertia, SpringDamper, Torque
from gearlib.registry import Scenario, SystemSpec, register
from gearlib.sensitivity import plain_scenario_sensitivity


def coupled_clutches(freq_hz=0.2, T2=0.4, T3=0.9):
    """J1 (w0 = 10 rad/s) - clutch1 - J2 - clutch2 - J3 - clutch3 - J4, driven by 10 sin(2 pi 5 t)
    on J1; clutch1 normal force 20 cos(2 pi 0.2 t) N, clutch2/3 steps to 20 N at T2/T3."""
    m = Model("CoupledClutches")
    m.sin1 = Sine(amplitude=10.0, f=5.0)
    m.sin2 = Sine(amplitude=1.0, f=freq_hz, phase=math.pi / 2)
    m.step1 = Step(start_time=T2)
    m.step2 = Step(start_time=T3)
    m.fixed = Fixed()
    m.torque = Torque(use_support=True)
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=10.0)
    for k in (2, 3, 4):
        m.add(f"J{k}", Inertia(J=1.0, phi0=0.0, w0=0.0))
    for k in (1, 2, 3):
        m.add(f"clutch{k}", Clutch(mu_k=0.5, cgeo=1.0, fn_max=20.0, peak=1.1))
    m.connect(m.sin1.y, m.torque.tau)
    m.connect(m.torque.flange, m.J1.flange_a)
    m.connect(m.torque.support, m.fixed.flange)
    chain = [m.J1, m.clutch1, m.J2, m.clutch2, m.J3, m.clutch3, m.J4]
    for a, b in pairwise(chain):
        m.connect(a.flange_b, b.flange_a)
    m.connect(m.sin2.y, m.clutch1.f_normalized)
    m.connect(m.step1.y, m.clutch2.f_normalized)
    m.connect(m.step2.y, m.clutch3.f_normalized)
    return m


CC_COLUMNS = (["J1.phi", "J1.w", "J2.w", "J3.w", "J4.w"]
              + [f"clutch{k}.{v}" for k in (1, 2, 3) for v in ("phi_rel", "w_rel", "tau", "mode")])


def _cc_run(sim, params, t_end=None, **_):
    return sim.run(t_end or 1.5, params=params)


def friction(start_time=0.5):
    """Modelica.Mechanics.Rotational.Examples.Friction: a drive torque 200 sin(100 t), switched
    off at ``start_time``, on inertia3 (J = 1, w0 = 100 rad/s) -> clutch (always engaged,
    fn_max = 160 N) -> inertia2 (J = 0.05, w0 = 90 rad/s) -> spring-damper (c = 160 N.m/rad,
    d = 1 N.m.s/rad) -> inertia1 (J = 1, w0 = 90 rad/s), which a brake (fn_max = 1600 N, engaged
    at ``start_time``) holds against the housing. Both friction elements: mu = 0.5, peak = 1,
    cgeo = 1 m."""
    m = Model("Friction")
    m.sine = Sine(amplitude=200.0, f=50.0 / math.pi)
    m.step2 = Step(height=-1.0, offset=1.0, start_time=start_time)
    m.product = Product()
    m.torque = Torque(use_support=True)
    m.inertia3 = Inertia(J=1.0, phi0=0.0, w0=100.0)
    m.clutch = Clutch(mu_k=0.5, cgeo=1.0, fn_max=160.0, peak=1.0)
    m.inertia2 = Inertia(J=0.05, phi0=0.0, w0=90.0)
    m.springDamper = SpringDamper(c=160.0, d=1.0)
    m.inertia1 = Inertia(J=1.0, phi0=0.0, w0=90.0)
    m.brake = Brake(mu_k=0.5, cgeo=1.0, fn_max=1600.0, peak=1.0, use_support=True)
    m.const = Constant(k=1.0)
    m.step = Step(start_time=start_time)
    m.fixed = Fixed()
    m.connect(m.sine.y, m.product.u1)
    m.connect(m.step2.y, m.product.u2)
    m.connect(m.product.y, m.torque.tau)
    m.connect(m.torque.support, m.fixed.flange)
    m.connect(m.torque.flange, m.inertia3.flange_a)
    chain = [m.inertia3, m.clutch, m.inertia2, m.springDamper, m.inertia1, m.brake]
    for a, b in pairwise(chain):
        m.connect(a.flange_b, b.flange_a)
    m.connect(m.brake.support, m.fixed.flange)
    m.connect(m.const.y, m.clutch.f_normalized)
    m.connect(m.step.y, m.brake.f_normalized)
    return m


FRICTION_COLUMNS = ["inertia1.w", "inertia2.w", "inertia3.w", "clutch.mode", "brake.mode",
                    "clutch.tau", "brake.tau", "springDamper.tau"]

register(SystemSpec(
    name="friction",
    description="MSL Rotational.Examples.Friction: drive with a clutch and a brake",
    build=friction,
    scenarios={"default": Scenario("friction", "MSL experiment, 0 to 3 s",
                                   lambda sim, params, t_end=None, **_: sim.run(t_end or 3.0,
                                                                               params=params),
                                   lambda res: {c: res[c] for c in FRICTION_COLUMNS},
                                   sensitivity=plain_scenario_sensitivity(3.0))},
    default_scenario="default",
    simulator_options={"dt": 1e-3, "rtol": 1e-9, "atol": 1e-11},
))

register(SystemSpec(
    name="coupled_clutches",
    description="MSL Rotational.Examples.CoupledClutches: 4 inertias, 3 clutches engaging/releasing",
    build=coupled_clutches,
    scenarios={"default": Scenario("coupled_clutches", "MSL experiment, 0 to 1.5 s", _cc_run,
                                   lambda res: {c: res[c] for c in CC_COLUMNS},
                                   sensitivity=plain_scenario_sensitivity(1.5))},
    default_scenario="default",
    simulator_options={"dt": 5e-4, "rtol": 1e-9, "atol": 1e-11},
))

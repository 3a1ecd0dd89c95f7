"""A small two-stage reduction drivetrain, the CLI's smoke-test system.

motor inertia -> gear stage 1 -> shaft 1 -> intermediate inertia -> gear stage 2 -> shaft 2 ->
load inertia with viscous drag. Scenario ``step``: a torque step on the motor at 0.1 s;
``sine``: a 5 Hz sinusoidal torque. All values are illustrative (assumed), chosen to give
lightly damped shaft modes at a few tens of hertz.
"""
from __future__ import annotations

from gearlib import Model
from gearlib.components.blocks import Sine, Step
from gearlib.components.rotational import (Damper, Fixed, IdealGear, Inertia, SpringDamper,
                                           Torque)
from gearlib.registry import Scenario, SystemSpec, register


def build(drive="step"):
    m = Model("two_stage")
    m.drive = Step(height=1.0, start_time=0.1) if drive == "step" else Sine(amplitude=1.0, f=5.0)
    m.torque = Torque()
    m.motor = Inertia(J=2e-3, phi0=0.0, w0=0.0)
    m.gear1 = IdealGear(ratio=4.0)
    m.shaft1 = SpringDamper(c=5e3, d=0.5)
    m.middle = Inertia(J=5e-3, phi0=0.0, w0=0.0)
    m.gear2 = IdealGear(ratio=3.0)
    m.shaft2 = SpringDamper(c=2e4, d=2.0)
    m.load = Inertia(J=0.5, phi0=0.0, w0=0.0)
    m.drag = Damper(d=0.2)
    m.ground = Fixed()
    m.connect(m.drive.y, m.torque.tau)
    m.connect(m.torque.flange, m.motor.flange_a)
    m.connect(m.motor.flange_b, m.gear1.flange_a)
    m.connect(m.gear1.flange_b, m.shaft1.flange_a)
    m.connect(m.shaft1.flange_b, m.middle.flange_a)
    m.connect(m.middle.flange_b, m.gear2.flange_a)
    m.connect(m.gear2.flange_b, m.shaft2.flange_a)
    m.connect(m.shaft2.flange_b, m.load.flange_a)
    m.connect(m.load.flange_b, m.drag.flange_a)
    m.connect(m.drag.flange_b, m.ground.flange)
    return m


COLUMNS = ["motor.w", "middle.w", "load.w", "shaft1.tau", "shaft2.tau"]


def _run(t_end):
    default_end = t_end

    def run(sim, params, t_end=None, **_):
        return sim.run(t_end or default_end, params=params)
    return run


def _columns(res):
    return list(COLUMNS)


register(SystemSpec(
    name="two_stage",
    description="motor inertia, two gear stages with compliant shafts, load with viscous drag",
    build=build,
    scenarios={
        "step": Scenario("step", "1 N m torque step on the motor at 0.1 s, 2 s", _run(2.0), _columns),
    },
    default_scenario="step",
))

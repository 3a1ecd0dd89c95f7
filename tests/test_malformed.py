"""Malformed-model catalogue (issue 8): broken models that users really write.

Every case asserts the exact gearlib error class (the most specific of the public classes in
``gearlib.errors``) and a message that names the component, port or parameter concerned and says
what to do. Cases already covered elsewhere are not repeated here (test_core: open torque input,
flange to signal output, duplicate name, two Fixed on one inertia, under-determined variable,
high-index constraint, bad inertia values, zero gear ratio, unknown parameter, ``Q(1, "N.m")``
for an inertia, integration failure; test_friction: negative fn_max, peak < 1, mu_s < mu_k,
clutch geometry, event budget, parallel clutches locking during a run; test_electrical: floating
circuits, non-positive R/L/k_emf; test_control: limits min > max at construction).

Decisions documented here (see also docs/checks.md):

- A model without differential states (a resistive circuit, signal blocks only) is valid and is
  simulated: its algebraic variables are evaluated on the output grid. A mode in which every
  state is removed (a stuck brake holding its only inertia) is valid too.
- A clutch or brake flange left open is valid: the element can only be stuck (it transmits
  nothing, so nothing can make it slip), as physics says.
- A rigid loop of ideal gears is always a modelling error: with consistent ratios its closing
  equation is redundant (over-determined); with inconsistent ratios the loop jams (the angles are
  forced to zero), which no real gear train is built to do. Both must be reported.
- Connecting the same pair of ports twice is harmless (a connection set is a set).

A bug found here in the engine (gearlib/simulate.py, reduce.py, modes.py) is pinned by an
``xfail(strict=True)`` test with the reason until it is fixed (none at present).
"""
import contextlib
import io
import json
import math
from itertools import pairwise
import re
import subprocess
import sys
import textwrap
import warnings

import casadi
import numpy as np
import pytest

import gearlib
from gearlib import Component, Flange, Model, Parameter, Q, der
from gearlib.cli import main as cli_main
from gearlib.components.actuators import ElectromagneticActuator
from gearlib.components.blocks import PID, Constant, Gain, Limiter, Ramp, Sine, Step, TimeTable
from gearlib.components.electrical import ConstantVoltage, DCMotor, Ground, Resistor
from gearlib.components.friction import FORWARD, FREE, STUCK, Brake, Clutch
from gearlib.components.rotational import (ConstantTorque, Damper, Fixed, IdealGear, Inertia,
                                           Spring, SpeedSensor, SpringDamper, Torque)
from gearlib.errors import (ConnectorError, EventBudgetError, GearlibError, ModelError,
                            ParameterError, SimulationError, StructureError)

PUBLIC = (EventBudgetError, SimulationError, StructureError, ConnectorError, ParameterError,
          ModelError, GearlibError)


@contextlib.contextmanager
def fails(cls, *patterns):
    """Expect a gearlib error whose most specific public class is ``cls`` and whose message
    matches every regular expression in ``patterns``."""
    with pytest.raises(GearlibError) as info:
        yield info
    err = info.value
    kind = next(c for c in type(err).__mro__ if c in PUBLIC)
    assert kind is cls, f"expected {cls.__name__}, got {type(err).__name__}: {err}"
    for p in patterns:
        assert re.search(p, str(err), re.S), f"{p!r} not found in: {err}"


def cli(*argv):
    """Run ``gearlib.cli.main`` and return (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli_main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def chain(m, *parts):
    """Connect flange_b of each part to flange_a of the next."""
    for a, b in pairwise(parts):
        m.connect(a.flange_b, b.flange_a)


def grounded_source(m, V=10.0):
    m.src = ConstantVoltage(V=V)
    m.gnd = Ground()
    m.connect(m.src.n, m.gnd.p)
    return m.src


# ==== ports and connections ======================================================================
def test_gear_with_support_option_but_open_support():
    """IdealGear(use_support=True) with nothing on its support: the reaction has nowhere to go."""
    m = Model("m")
    m.A = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m.g = IdealGear(ratio=2.0, use_support=True)
    m.B = Inertia(J=1.0)
    chain(m, m.A, m.g, m.B)
    with fails(ConnectorError, r"SupportConnector 'g\.support'", r"must be connected",
               r"e\.g\. a Fixed", r"IdealGear 'g' with use_support=False"):
        gearlib.Simulator(m)


def test_dc_motor_with_support_option_but_open_stator():
    m = Model("m")
    src = grounded_source(m)
    m.mot = DCMotor(R=1.0, L=1e-3, k_emf=0.1, J=1e-3, use_support=True)
    m.connect(src.p, m.mot.p)
    m.connect(m.mot.n, src.n)
    with fails(ConnectorError, r"'mot\.support' \(stator \(housing\)\) must be connected",
               r"DCMotor 'mot' with use_support=False"):
        gearlib.Simulator(m)


def test_brake_with_support_option_but_open_support():
    m = Model("m")
    m.J = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m.brake = Brake(mu_k=0.3, cgeo=0.1, fn_max=100.0, use_support=True)
    m.f = Constant(k=1.0)
    m.connect(m.J.flange_b, m.brake.flange_a)
    m.connect(m.f.y, m.brake.f_normalized)
    with fails(ConnectorError, r"'brake\.support'", r"must be connected", r"Fixed"):
        gearlib.Simulator(m)


def test_flange_connected_to_a_pin():
    m = Model("m")
    m.J = Inertia(J=1.0)
    m.R = Resistor(R=1.0)
    with fails(ConnectorError, r"cannot connect FlangeConnector 'J\.flange_a' \(rotational\) to "
                               r"PinConnector 'R\.p' \(electrical\)", r"same domain", r"EMF"):
        m.connect(m.J.flange_a, m.R.p)
        gearlib.Simulator(m)


def test_pin_connected_to_a_signal():
    m = Model("m")
    grounded_source(m)
    m.k = Constant(k=1.0)
    m.R = Resistor(R=1.0)
    m.connect(m.src.p, m.R.n)
    with fails(ConnectorError, r"RealOutputConnector 'k\.y' \(signal\) to PinConnector 'R\.p' "
                               r"\(electrical\)", r"same domain"):
        m.connect(m.k.y, m.R.p)
        gearlib.Simulator(m)


def test_two_signal_outputs_drive_one_input():
    m = Model("m")
    m.c1 = Constant(k=1.0)
    m.c2 = Constant(k=2.0)
    m.torque = Torque()
    m.J = Inertia(J=1.0)
    m.connect(m.torque.flange, m.J.flange_a)
    m.connect(m.c1.y, m.torque.tau)
    m.connect(m.c2.y, m.torque.tau)
    with fails(ConnectorError, r"torque\.tau", r"more than one signal drives it \(c1\.y, c2\.y\)",
               r"remove all but one", r"Add block"):
        gearlib.Simulator(m)


def test_two_inputs_joined_without_a_source():
    m = Model("m")
    m.t1 = Torque()
    m.t2 = Torque()
    m.J = Inertia(J=1.0)
    m.connect(m.t1.flange, m.J.flange_a)
    m.connect(m.t2.flange, m.J.flange_b)
    m.connect(m.t1.tau, m.t2.tau)
    with fails(ConnectorError, r"signal input\(s\) t1\.tau, t2\.tau have no source",
               r"connect a signal output"):
        gearlib.Simulator(m)


def test_port_connected_to_itself():
    m = Model("m")
    m.J = Inertia(J=1.0)
    m.connect(m.J.flange_a, m.J.flange_a)
    with fails(ConnectorError, r"J\.flange_a is connected to itself"):
        gearlib.Simulator(m)


def test_port_of_a_component_that_was_never_added():
    m = Model("m")
    m.J = Inertia(J=1.0)
    stray = Inertia(J=2.0)  # forgot m.stray = ...
    m.connect(m.J.flange_b, stray.flange_a)
    with fails(ConnectorError, r"connect\(J\.flange_b, flange_a\)",
               r"is not a port of Model 'm' or of its children"):
        gearlib.Simulator(m)


def test_connect_given_a_variable_instead_of_a_port():
    m = Model("m")
    m.J = Inertia(J=1.0)
    m.K = Inertia(J=1.0)
    with fails(ModelError, r"connect\(\) takes ports, but J\.w is a variable of Inertia 'J'",
               r"connect one of its ports \(flange_a, flange_b\)", r"sensor"):
        m.connect(m.J.w, m.K.flange_a)


def test_port_that_the_options_do_not_create():
    m = Model("m")
    m.c = Clutch(mu_k=0.3, cgeo=0.1, normal_force="absolute")
    m.g = IdealGear(ratio=2.0)
    with fails(ConnectorError, r"Clutch 'c' has no port 'f_normalized'",
               r"normal_force='absolute'"):
        _ = m.c.f_normalized
    with fails(ConnectorError, r"IdealGear 'g' has no port 'support'",
               r"build the component with use_support=True"):
        _ = m.g.support
    assert not hasattr(m.g, "support")  # still an AttributeError for hasattr/getattr


def test_clutch_normal_force_input_left_open():
    m = Model("m")
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=10.0)
    m.c = Clutch(mu_k=0.3, cgeo=0.1, fn_max=100.0)
    m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    chain(m, m.J1, m.c, m.J2)
    with fails(ConnectorError, r"signal input 'c\.f_normalized'", r"not connected",
               r"connect it to a signal source"):
        gearlib.Simulator(m)


def test_pid_measurement_left_open():
    m = Model("m")
    m.J = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.torque = Torque()
    m.pid = PID(kp=1.0, kI=0.5)
    m.setpoint = Constant(k=10.0)
    m.connect(m.torque.flange, m.J.flange_a)
    m.connect(m.setpoint.y, m.pid.u_s)
    m.connect(m.pid.y, m.torque.tau)
    with fails(ConnectorError, r"signal input 'pid\.u_m' \(measurement\) is not connected"):
        gearlib.Simulator(m)


# ==== names ======================================================================================
def test_same_instance_added_twice():
    m = Model("m")
    shaft = SpringDamper(c=1e3, d=1.0)
    m.s1 = shaft
    with fails(ModelError, r"SpringDamper 's1' is already part of Model 'm'",
               r"create a new instance"):
        m.s2 = shaft


def test_model_parameter_named_like_a_component():
    m = Model("m")
    m.J1 = Inertia(J=1.0)
    with fails(ModelError, r"duplicate parameter name 'J1'"):
        m.parameter("J1", 2.0, "kg.m2")


class _Drive(Component):
    """A composite whose child takes the name of its own port."""
    flange = Flange("output")

    def build(self):
        self.flange = Inertia(J=1.0)


def test_child_named_like_a_port_of_its_parent():
    with fails(ModelError, r"_Drive: duplicate name 'flange'", r"unique name"):
        _Drive()


# ==== structure: rigid loops, sources that fight, stuck loops ====================================
def _gear_loop(r1, r2, w0=None):
    """A and B joined by two ideal gears in parallel: a rigid kinematic loop."""
    m = Model("loop")
    m.A = Inertia(J=1.0, phi0=0.0, w0=w0)
    m.B = Inertia(J=2.0)
    m.g1 = IdealGear(ratio=r1)
    m.g2 = IdealGear(ratio=r2)
    m.connect(m.A.flange_b, m.g1.flange_a)
    m.connect(m.g1.flange_b, m.B.flange_a)
    m.connect(m.A.flange_a, m.g2.flange_a)
    m.connect(m.g2.flange_b, m.B.flange_b)
    return m


def test_rigid_gear_loop_with_consistent_ratios_is_over_determined():
    with fails(StructureError, r"over-determined", r"g2\.flange_b", r"rigid loop"):
        gearlib.Simulator(_gear_loop(2.0, 2.0))


def test_rigid_gear_loop_with_inconsistent_ratios_is_reported():
    with fails(StructureError, r"g1|g2", r"rigid loop|jam"):
        gearlib.simulate(_gear_loop(2.0, 3.0, w0=1.0), 0.1)


def test_fixed_at_both_ends_of_a_gear_train():
    m = Model("m")
    m.f1 = Fixed()
    m.f2 = Fixed()
    m.g = IdealGear(ratio=3.0)
    m.J = Inertia(J=1.0)
    m.connect(m.f1.flange, m.g.flange_a)
    chain(m, m.g, m.J)
    m.connect(m.J.flange_b, m.f2.flange)
    with fails(StructureError, r"over-determined", r"already fixed by Fixed 'f2' and Fixed 'f1'",
               r"two sources fixing the same speed or angle"):
        gearlib.Simulator(m)


class _Speed(Component):
    """A user-written ideal speed source: ``der(flange.phi) = w_ref``."""
    w_ref = Parameter(1.0, "rad/s", "prescribed speed")
    flange = Flange("driven flange")

    def equations(self):
        return [der(self.flange.phi) == self.w_ref]


def test_two_speed_sources_on_one_inertia():
    m = Model("m")
    m.s1 = _Speed(w_ref=1.0)
    m.s2 = _Speed(w_ref=2.0)
    m.J = Inertia(J=1.0)
    m.connect(m.s1.flange, m.J.flange_a)
    m.connect(m.s2.flange, m.J.flange_b)
    with fails(StructureError, r"over-determined", r"_Speed 's2' and _Speed 's1'",
               r"two sources fixing the same speed"):
        gearlib.simulate(m, 0.1)


def test_inertia_with_its_two_flanges_joined():
    m = Model("m")
    m.J = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m.connect(m.J.flange_a, m.J.flange_b)
    with fails(StructureError, r"over-determined", r"connection set \{J\.flange_a, J\.flange_b\}"):
        gearlib.Simulator(m)


def test_a_torque_source_with_its_flange_open():
    """An open flange carries no torque; a ConstantTorque on it contradicts that: the message
    names the open port and the source, not a rigid loop."""
    from gearlib.components.rotational import ConstantTorque
    m = Model("m")
    m.J = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.src = ConstantTorque(tau_constant=2.0)
    with fails(StructureError, r"FlangeConnector 'src\.flange' is connected to nothing",
               r"ConstantTorque 'src' sets that flow", r"Connect FlangeConnector 'src\.flange'"):
        gearlib.Simulator(m)


def test_stuck_clutch_beside_a_rigid_shaft():
    """A clutch bridging two inertias that are also joined rigidly: stuck, its hold repeats the
    rigid joint, and no capacity-based rule can split a torque with a joint that has none."""
    m = Model("bridged")
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.c = Clutch(mu_k=0.5, cgeo=1.0, fn_max=10.0)
    m.f = Constant(k=1.0)
    chain(m, m.J1, m.c, m.J2)
    m.connect(m.J1.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    with fails(StructureError, r"in mode \[c=stuck\]", r"over-determined",
               r"Clutch 'c' in mode stuck", r"stuck clutches closing a kinematic loop"):
        gearlib.simulate(m, 0.5)


def test_pinned_sliding_mode_that_names_no_rigid_mode():
    """A sliding mode's ``Pinned`` names the element's rigid mode (the one with the ``Hold``),
    in which the torque it would carry stuck is evaluated: a mode without a hold or a code the
    element does not have is an error naming both, when the model is built; so are a ``Pinned``
    without an ``Invariant`` and a ``pinned=`` that is no ``Pinned``."""
    def model(rigid):
        class OddClutch(Clutch):
            def modes(self):
                ms = super().modes()
                ms.modes[FORWARD].pinned = gearlib.Pinned(rigid, ms.modes[FORWARD].pinned.invariant)
                return ms

        m = Model("odd")
        m.J1 = Inertia(J=1.0, phi0=0.0, w0=1.0)
        m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
        m.c = OddClutch(mu_k=0.5, cgeo=1.0, fn_max=10.0)
        m.f = Constant(k=1.0)
        chain(m, m.J1, m.c, m.J2)
        m.connect(m.f.y, m.c.f_normalized)
        return m

    with fails(ModelError, r"Clutch 'c'", r"mode 'forward' is pinned to mode 2, which \(free\) "
                           r"holds nothing", r"Pinned\(rigid=\) names the mode with the Hold"):
        gearlib.Simulator(model(FREE))
    with fails(ModelError, r"Clutch 'c'", r"pinned to mode 7, which is not one of its modes"):
        gearlib.Simulator(model(7))
    with fails(ModelError, r"Pinned: invariant must be an Invariant"):
        gearlib.Pinned(STUCK, "tau >= tau0_max")
    with fails(ModelError, r"mode 'slide': pinned must be a Pinned"):
        gearlib.Mode("slide", [], pinned=STUCK)


def test_clutch_with_an_open_driven_flange_stays_stuck():
    """Valid: with nothing on its driven side a clutch transmits nothing and cannot slip."""
    m = Model("m")
    m.t = ConstantTorque(tau_constant=1.0)
    m.motor = Inertia(J=0.01, phi0=0.0, w0=100.0)
    m.clutch = Clutch(mu_k=0.3, cgeo=0.05, fn_max=2000.0)
    m.pedal = Step(start_time=0.1)
    m.connect(m.t.flange, m.motor.flange_a)
    m.connect(m.motor.flange_b, m.clutch.flange_a)
    m.connect(m.pedal.y, m.clutch.f_normalized)
    res = gearlib.simulate(m, 0.5)
    assert np.all(res["clutch.tau"] == 0) and np.all(res["clutch.w_rel"] == 0)
    np.testing.assert_allclose(res["motor.w"], 100.0 + res.time / 0.01, rtol=1e-9)


# ==== start values that contradict the model ====================================================
def test_fixed_start_speed_of_an_inertia_held_by_a_fixed_flange():
    m = Model("m")
    m.f = Fixed()
    m.J = Inertia(J=1.0, phi0=0.5, w0=1.0)
    m.connect(m.f.flange, m.J.flange_a)
    with fails(ModelError, r"J\.(phi|w)", r"Fixed 'f'|fixed"):
        gearlib.simulate(m, 0.1)


def _spinning_brake(**brake_options):
    """An inertia spinning at 5 rad/s (fixed start speed) against a brake closed at fn_max = 1."""
    m = Model("m")
    m.J = Inertia(J=1.0, phi0=0.0, w0=5.0)
    m.brake = Brake(mu_k=0.5, cgeo=1.0, fn_max=1.0, **brake_options)
    m.f = Constant(k=1.0)
    m.connect(m.J.flange_b, m.brake.flange_a)
    m.connect(m.f.y, m.brake.f_normalized)
    return m


def test_brake_told_to_start_stuck_while_its_inertia_spins():
    m = _spinning_brake(start_mode=STUCK)
    res = gearlib.simulate(m, 1.0)
    # the fixed start speed rules out sticking: it slides and decelerates at mu fn cgeo / J
    assert res["brake.mode"][0] == FORWARD
    assert res["J.w"][0] == 5.0
    assert res.at("J.w", 1.0) == pytest.approx(4.5, rel=1e-8)


def test_initial_mode_names_an_unknown_element():
    m = _spinning_brake()
    with fails(ModelError, r"initial_mode", r"'brak'", r"brake"):
        gearlib.simulate(m, 0.1, initial_mode={"brak": FORWARD})


def test_initial_mode_that_the_fixed_start_speed_rules_out():
    """An explicit initial_mode is not second-guessed: stuck contradicts w0 = 5."""
    m = _spinning_brake()
    with fails(ModelError, r"initial_mode \[brake=stuck\] is not consistent with the start values",
               r"J\.w = 5 \(from J\.w0\) contradicts Brake 'brake' in mode stuck",
               r"leave J\.w0 unset"):
        gearlib.simulate(m, 0.1, initial_mode={"brake": STUCK})


# ==== models without differential states (valid) ================================================
def test_purely_algebraic_circuit_simulates():
    m = Model("divider")
    src = grounded_source(m, V=12.0)
    m.R1 = Resistor(R=4.0)
    m.R2 = Resistor(R=2.0)
    m.connect(src.p, m.R1.p)
    m.connect(m.R1.n, m.R2.p)
    m.connect(m.R2.n, src.n)
    sim = gearlib.Simulator(m, energy=True)
    assert sim.modes.dae(()).nx == 0
    res = sim.run(2.0)
    np.testing.assert_allclose(res["R1.i"], 2.0, rtol=1e-12)
    np.testing.assert_allclose(res["R2.v"], 4.0, rtol=1e-12)
    np.testing.assert_allclose(res["energy.dissipated"], 24.0 * res.time, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res["energy.supplied"], res["energy.dissipated"], rtol=1e-9,
                               atol=1e-12)


def test_signal_blocks_alone_simulate():
    m = Model("blocks")
    m.s = Sine(amplitude=2.0, f=3.0)
    m.g = Gain(k=-1.5)
    m.connect(m.s.y, m.g.u)
    res = gearlib.simulate(m, 1.0)
    np.testing.assert_allclose(res["g.y"], -3.0 * np.sin(6 * math.pi * res.time), atol=1e-12)


def _held(phi0=None):
    """A constant torque on an inertia held by an engaged brake."""
    m = Model("held")
    m.t = ConstantTorque(tau_constant=3.0)
    m.J = Inertia(J=2.0, phi0=phi0, w0=0.0)
    m.brake = Brake(mu_k=0.5, cgeo=1.0, fn_max=10.0)
    m.f = Constant(k=1.0)
    m.connect(m.t.flange, m.J.flange_a)
    m.connect(m.J.flange_b, m.brake.flange_a)
    m.connect(m.f.y, m.brake.f_normalized)
    return m


def test_mode_without_any_state_holds_and_audits_energy():
    """A stuck brake removes the only inertia's states: the mode has no state at all."""
    sim = gearlib.Simulator(_held(), energy=True)
    res = sim.run(1.0)
    assert sim.modes.dae((STUCK,)).nx == 0
    assert not res.events and np.all(res["brake.mode"] == STUCK)
    np.testing.assert_allclose(res["brake.tau"], 3.0, rtol=1e-12)
    assert np.all(res["J.phi"] == 0) and np.all(res["J.w"] == 0)
    assert np.all(res["energy.supplied"] == 0) and np.all(res["energy.dissipated"] == 0)


def test_stuck_start_keeps_the_fixed_start_angle():
    res = gearlib.simulate(_held(phi0=0.25), 0.1)
    assert np.all(res["brake.mode"] == STUCK)
    np.testing.assert_allclose(res["J.phi"], 0.25, rtol=1e-15)


# ==== parameter values ===========================================================================
def _free_end_spring_damper(d):
    m = Model("m")
    m.s = SpringDamper(c=100.0, d=d)  # flange_a left open
    m.J = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m.connect(m.s.flange_b, m.J.flange_a)
    return m


def test_override_of_a_coefficient_the_reduction_took_as_zero():
    """Built with d = 0 the damper term is left out of the reduced equations (the free end
    follows like a Spring's); a run that sets d != 0 would need other equations."""
    sim = gearlib.Simulator(_free_end_spring_damper(0.0))
    res = sim.run(0.2)
    assert np.all(res["s.tau"] == 0) and np.all(res["s.w_rel"] == 0)
    with fails(ParameterError, r"SpringDamper 's'", r"s\.d\)? was 0 when the model was built",
               r"with the parameters of this run it is -?2", r"Build a new Simulator"):
        sim.run(0.2, params={"s.d": 2.0})


def test_override_that_makes_a_divisor_zero():
    sim = gearlib.Simulator(_free_end_spring_damper(2.0))
    sim.run(0.2)
    with fails(ParameterError, r"SpringDamper 's'", r"by dividing by \(-s\.d\), which is 0 with "
                                                   r"the parameters of this run"):
        sim.run(0.2, params={"s.d": 0.0})


@pytest.mark.parametrize("make, pattern", [
    (lambda: SpringDamper(c=-1e3, d=1.0), r"x\.c \(SpringDamper 'x'\) = -1000 \[N\.m/rad\] must be > 0"),
    (lambda: Spring(c=0.0), r"x\.c .* must be > 0"),
    (lambda: Damper(d=-0.5), r"x\.d .* must be >= 0"),
    (lambda: Inertia(J=1.0, w0=math.inf), r"x\.w0 .* = inf is not finite"),
    (lambda: IdealGear(ratio=math.inf), r"x\.ratio .* = inf is not finite"),
    (lambda: Clutch(mu_k=math.nan, cgeo=0.1), r"x\.mu_k .* = nan is not finite"),
    (lambda: Clutch(mu_k=0.3, mu_s=0.4, w_stb=0.0, cgeo=0.1), r"x\.w_stb .* must be > 0"),
    (lambda: Clutch(mu_k=0.3, cgeo=-0.1), r"x\.cgeo .* must be > 0"),
    (lambda: Brake(mu_k=0.3, cgeo=0.1, fn_max=math.inf), r"x\.fn_max .* not finite"),
    (lambda: Step(start_time=math.nan), r"x\.start_time .* not finite"),
    (lambda: Ramp(duration=0.0), r"x\.duration .* must be > 0"),
    (lambda: Sine(f=-2.0), r"x\.f .* must be >= 0"),
    (lambda: TimeTable(times=[0.0, 1.0], values=[0.0, math.inf]), r"x\.values\[1\] .* not finite"),
    (lambda: ConstantTorque(tau_constant=math.nan), r"x\.tau_constant .* not finite"),
])
def test_parameter_outside_its_physical_range(make, pattern):
    m = Model("m")
    m.x = make()
    for name, port in m.x._ports.items():
        if port.is_signal and port.direction == "input":
            m.add(f"in_{name}", Constant(k=1.0))
            m.connect(m[f"in_{name}"].y, getattr(m.x, name))
    with fails(ParameterError, pattern):
        gearlib.Simulator(m)


def test_required_parameter_missing():
    with fails(ParameterError, r"Inertia: parameter 'J' is required \(moment of inertia\)"):
        Inertia(phi0=0.0)


def test_parameter_given_as_text():
    with fails(ParameterError, r"Inertia: parameter J must be a number, a Quantity or an "
                               r"expression of other parameters, got '0\.5'"):
        Inertia(J="0.5")


def _pid_loop(**pid):
    m = Model("loop")
    m.J = Inertia(J=0.1, phi0=0.0, w0=0.0)
    m.torque = Torque()
    m.speed = SpeedSensor()
    m.pid = PID(**pid)
    m.setpoint = Constant(k=10.0)
    m.connect(m.torque.flange, m.J.flange_a)
    m.connect(m.J.flange_b, m.speed.flange)
    m.connect(m.setpoint.y, m.pid.u_s)
    m.connect(m.speed.w, m.pid.u_m)
    m.connect(m.pid.y, m.torque.tau)
    return m


def test_pid_limits_swapped_by_an_override():
    """Construction checks u_min <= u_max (test_control); an override must not slip past."""
    sim = gearlib.Simulator(_pid_loop(kp=1.0, kI=1.0, u_max=24.0, u_min=-24.0))
    with fails(ParameterError, r"PID 'pid': u_min = 30 is greater than u_max = 24",
               r"lower limit must not exceed the upper one"):
        sim.run(0.1, params={"pid.u_min": 30.0})
    sim.run(0.1, params={"pid.u_min": -30.0})  # a consistent override runs


def test_limiter_with_negative_upper_limit_and_default_lower_limit():
    m = Model("m")
    m.c = Constant(k=0.0)
    m.lim = Limiter(u_max=1.0)
    m.connect(m.c.y, m.lim.u)
    sim = gearlib.Simulator(m)
    with fails(ParameterError, r"Limiter 'lim': u_max = -2 < 0 with the default u_min = -u_max",
               r"give u_min"):
        sim.run(0.1, params={"lim.u_max": -2.0})


def test_time_table_made_non_increasing_by_an_override():
    m = Model("m")
    m.tt = TimeTable(times=[0.0, 0.5, 1.0], values=[0.0, 1.0, 0.0])
    m.g = Gain(k=1.0)
    m.connect(m.tt.y, m.g.u)
    sim = gearlib.Simulator(m)
    with fails(ParameterError, r"TimeTable 'tt': times must be strictly increasing"):
        sim.run(1.0, params={"tt.times[1]": 1.0})


@pytest.mark.parametrize("make, pattern", [
    (lambda: Inertia(J=Q(0.102, "oz.in")), r"parameter J: unit 'oz\.in' \(kg\.m\^2\.s\^-2\) is "
                                           r"not compatible with the declared unit 'kg\.m2'"),
    (lambda: ConstantTorque(tau_constant=Q(100.0, "rpm")), r"tau_constant: unit 'rpm'"),
    (lambda: SpringDamper(c=Q(1e3, "N.m"), d=Q(2.0, "N.m/rad")), r"parameter d: unit 'N\.m/rad' "
                                                                 r".*'N\.m\.s/rad'"),
    (lambda: Inertia(J=Q(1.0, "furlong")), r"parameter J: unknown unit 'furlong'"),
])
def test_units_mistakes(make, pattern):
    with fails(ParameterError, pattern):
        make()


# ==== floating circuits (extensions) ============================================================
def test_floating_clutch_coil():
    m = Model("m")
    m.src = ConstantVoltage(V=12.0)
    m.coil = ElectromagneticActuator(A_p=1e-3, N_w=100.0, h0=1e-3, R_c=2.0)
    m.connect(m.src.p, m.coil.p)
    m.connect(m.coil.n, m.src.n)
    with fails(StructureError, r"circuit of ConstantVoltage 'src', ElectromagneticActuator 'coil'",
               r"no reference potential", r"connect a Ground"):
        gearlib.FlatSystem(m)


def test_only_the_ungrounded_motor_of_two_coupled_motors_is_named():
    m = Model("m")
    m.g = Ground()
    for k in (1, 2):
        m.add(f"s{k}", ConstantVoltage(V=10.0))
        m.add(f"m{k}", DCMotor(R=1.0, L=1e-3, k_emf=0.1, J=1e-3))
        m.connect(m[f"s{k}"].p, m[f"m{k}"].p)
        m.connect(m[f"m{k}"].n, m[f"s{k}"].n)
    m.connect(m.s1.n, m.g.p)
    m.connect(m.m1.flange, m.m2.flange)  # a shaft does not carry a reference potential
    with fails(StructureError, r"ConstantVoltage 's2'", r"EMF 'm2\.emf'", r"connect a Ground") as info:
        gearlib.FlatSystem(m)
    assert "'s1'" not in str(info.value) and "m1." not in str(info.value)


# ==== command line ==============================================================================
def test_cli_unknown_set_name(tmp_path):
    rc, out, err = cli("run", "two_stage", "--set", "motor.JJ=1e-3", "--out", str(tmp_path / "o"))
    assert rc == 2 and not out
    assert re.search(r"^error: unknown parameter 'motor\.JJ'; did you mean motor\.J\b", err)
    rc, _, err = cli("run", "two_stage", "--set", "motor.JJ=1[g.m2]", "--out", str(tmp_path / "o"))
    assert rc == 2
    assert "--set motor.JJ: unknown parameter (gearlib params SYSTEM lists them)" in err
    assert not (tmp_path / "o" / "step.csv").exists()


@pytest.mark.parametrize("item, pattern", [
    ("motor.J", r"--set 'motor\.J': expected NAME=VALUE or NAME=VALUE\[unit\]"),
    ("motor.J=abc", r"--set 'motor\.J=abc': 'abc' is not a number"),
    ("motor.J=nan", r"--set 'motor\.J=nan': the value must be finite"),
    ("motor.J=1e-3[kg.m2", r"expected NAME=VALUE or NAME=VALUE\[unit\]"),
    ("motor.J=1[furlong]", r"unknown unit 'furlong'"),
    ("motor.J=1[N.m]", r"cannot convert 'N\.m' \(kg\.m\^2\.s\^-2\) to 'kg\.m2'"),
    ("motor.J=-2e-3", r"parameter motor\.J \(Inertia 'motor'\) = -0\.002 \[kg\.m2\] must be > 0"),
])
def test_cli_badly_formed_set_value(tmp_path, item, pattern):
    rc, out, err = cli("run", "two_stage", "--set", item, "--out", str(tmp_path))
    assert rc == 2 and not out
    assert err.startswith("error: ") and re.search(pattern, err), err
    assert not list(tmp_path.iterdir())  # nothing written


def test_cli_unknown_scenario_and_system(tmp_path):
    rc, _, err = cli("run", "two_stage", "--scenario", "launch", "--out", str(tmp_path))
    assert rc == 2 and "system 'two_stage' has no scenario 'launch'; scenarios: step" in err
    rc, _, err = cli("run", "two_stages", "--out", str(tmp_path))
    assert rc == 2 and "unknown system 'two_stages'; did you mean two_stage?" in err
    rc, _, err = cli("params", "two_stages")
    assert rc == 2 and "unknown system 'two_stages'" in err


def test_cli_output_directory_that_cannot_be_written(tmp_path):
    blocker = tmp_path / "results.txt"
    blocker.write_text("a file where the directory should go\n")
    for out, why in ((blocker, "File exists"), (blocker / "run1", "Not a directory")):
        rc, stdout, err = cli("run", "two_stage", "--out", str(out))
        assert rc == 2 and not stdout
        assert f"cannot create the output directory '{out}': {why}" in err
        assert "choose another --out directory" in err
    assert blocker.read_text() == "a file where the directory should go\n"


# ==== massless node between a Stribeck clutch and a compliance ================================
def _in_subprocess(code, budget):
    """Run ``code`` in a fresh interpreter; it prints one JSON line. None if over budget."""
    try:
        p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                           text=True, timeout=budget)
    except subprocess.TimeoutExpired:
        return None
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no result (exit {p.returncode}): {p.stderr[-2000:]}"
    return json.loads(lines[-1])


_MASSLESS = """
import json
import gearlib
from gearlib import Model
from gearlib.components.rotational import Inertia, IdealGear, Spring, SpringDamper
from gearlib.components.friction import Clutch
from gearlib.components.blocks import Step
m = Model("launch")
m.motor = Inertia(J=0.01, phi0=0.0, w0=100.0)
m.clutch = Clutch(mu_k=0.3, mu_s=0.4, cgeo=0.05, fn_max=2000.0)
m.gear = IdealGear(ratio=-3.5)              # no inertia between clutch and shaft
m.shaft = {shaft}
m.load = Inertia(J=0.5, phi0=0.0, w0=0.0)
m.pedal = Step(start_time=0.1)
chain = [m.motor, m.clutch, m.gear, m.shaft, m.load]
for a, b in zip(chain, chain[1:]):
    m.connect(a.flange_b, b.flange_a)
m.connect(m.pedal.y, m.clutch.f_normalized)
try:
    res = gearlib.simulate(m, 1.0)
    print(json.dumps({{"ok": True, "events": len(res.events)}}))
except gearlib.GearlibError as exc:
    print(json.dumps({{"ok": False, "cls": type(exc).__name__, "msg": str(exc)}}))
"""


def _launch(disk):
    """README's launch drivetrain, with or without the clutch disk inertia."""
    m = Model("launch")
    m.motor = Inertia(J=0.01, phi0=0.0, w0=100.0)
    m.clutch = Clutch(mu_k=0.3, mu_s=0.4, cgeo=0.05, fn_max=2000.0)
    if disk:
        m.disk = Inertia(J=0.002, phi0=0.0, w0=0.0)
    m.gear = IdealGear(ratio=-3.5)
    m.shaft = SpringDamper(c=2e4, d=5.0)
    m.load = Inertia(J=0.5, phi0=0.0, w0=0.0)
    m.pedal = Step(start_time=0.1)
    chain(m, *([m.motor, m.clutch] + ([m.disk] if disk else []) + [m.gear, m.shaft, m.load]))
    m.connect(m.pedal.y, m.clutch.f_normalized)
    return m


def test_massless_node_behind_a_clutch_is_pointed_at_when_the_model_is_built():
    with pytest.warns(UserWarning, match=r"Clutch 'clutch': the node at clutch\.flange_b "
                      r"\(clutch\.flange_b, gear\.flange_a, gear\.flange_b, shaft\.flange_a\) "
                      r"has no inertia and is driven by SpringDamper 'shaft'.*Stribeck.*"
                      r"Put an inertia on clutch\.flange_b"):
        gearlib.FlatSystem(_launch(disk=False))


def test_massless_node_at_a_brake_is_pointed_at():
    m = Model("m")
    m.J = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m.shaft = Spring(c=1e3)
    m.brake = Brake(mu_k=0.3, mu_s=0.5, cgeo=0.1, fn_max=100.0)
    m.f = Constant(k=1.0)
    chain(m, m.J, m.shaft, m.brake)
    m.connect(m.f.y, m.brake.f_normalized)
    with pytest.warns(UserWarning, match=r"Brake 'brake': the node at brake\.flange_a .*"
                                         r"driven by Spring 'shaft'"):
        gearlib.FlatSystem(m)


def test_no_massless_warning_for_well_formed_drivetrains():
    from gearlib import registry
    models = [_launch(disk=True)] + [spec.build() for spec in registry.systems().values()]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        for model in models:
            gearlib.FlatSystem(model)


def test_massless_node_between_stribeck_clutch_and_spring_damper_is_pointed_at():
    out = _in_subprocess(_MASSLESS.format(shaft="SpringDamper(c=2e4, d=5.0)"), budget=12)
    assert out is not None, "no answer within 12 s"
    assert not out["ok"] and out["cls"] == "SimulationError"
    assert re.search(r"clutch", out["msg"]) and re.search(r"inertia|massless", out["msg"]), out


def test_massless_node_between_stribeck_clutch_and_pure_spring_does_not_hang():
    out = _in_subprocess(_MASSLESS.format(shaft="Spring(c=2e4)"), budget=12)
    assert out is not None, "hang: no answer within 12 s"
    assert not out["ok"] and out["cls"] in ("SimulationError", "StructureError")
    assert re.search(r"clutch", out["msg"])


# ==== failure reporting: the error says when, where, who and from which state; results kept ====
class _Runaway(Component):
    """A user-written torque that grows with the square of the speed: finite-time blow-up."""
    k = Parameter(1.0, "N.m.s2/rad2", "gain")
    flange = Flange("driven flange")
    w = gearlib.Variable("rad/s", "flange speed")

    def equations(self):
        return [self.w == der(self.flange.phi), self.flange.tau == -self.k * self.w ** 2]


def runaway():
    """J1 (w0 = 1) with the runaway torque, a clutch to J2: w -> inf before t = 1 s."""
    m = Model("runaway")
    m.push = _Runaway(k=1.0)
    m.J1 = Inertia(J=0.5, phi0=0.0, w0=1.0)
    m.clutch = Clutch(mu_k=0.5, cgeo=1.0, fn_max=2.0)
    m.J2 = Inertia(J=0.5, phi0=0.0, w0=1.0)
    m.f = Constant(k=1.0)
    m.connect(m.push.flange, m.J1.flange_a)
    chain(m, m.J1, m.clutch, m.J2)
    m.connect(m.f.y, m.clutch.f_normalized)
    return m


def chatter():
    from gearlib.systems.msl import coupled_clutches
    return coupled_clutches()


@pytest.fixture(scope="module")
def runaway_failure():
    with pytest.raises(GearlibError) as info:
        gearlib.simulate(runaway(), 2.0, dt=1e-3, max_steps=2000)
    return info.value


def test_integration_failure_reports_time_mode_and_last_good_state(runaway_failure):
    err = runaway_failure
    with fails(SimulationError, r"integration failed in mode \[clutch=backward\]",
               r"at t = 0\.\d+ s \(the last good state"):
        raise err
    assert type(err) is SimulationError
    assert 0.5 < err.time < 1.0 and err.mode.startswith("[clutch=")
    assert err.state["J1.w"] > 10.0 and np.isfinite(list(err.state.values())).all()
    res = err.result
    assert not res.complete and res.message == "integration failed"
    assert res.t_end == pytest.approx(err.time)
    assert res["J1.w"][-1] == pytest.approx(err.state["J1.w"])
    assert np.all(np.isfinite(res["J1.w"]))


def test_integration_failure_names_the_state_that_diverges(runaway_failure):
    assert isinstance(runaway_failure, SimulationError)
    assert re.search(r"J1\.w|push", str(runaway_failure)), str(runaway_failure)


def test_event_budget_error_reports_time_mode_component_and_keeps_results():
    sim = gearlib.Simulator(chatter(), max_events=6, dt=5e-4)
    with fails(EventBudgetError, r"event budget of 6 mode switches exhausted at t = 1\.00\d+ s",
               r"clutch1 chatters", r"Raise max_events or check the friction and normal-force "
                                    r"parameters of clutch1") as info:
        sim.run(1.5)
    err = info.value
    res = err.result
    assert err.time == res.events[-1].time == pytest.approx(res.t_end)
    assert re.fullmatch(r"\[clutch1=\w+, clutch2=\w+, clutch3=\w+\]", err.mode)
    assert not res.complete and res.message == "event budget exhausted"
    assert np.all(np.isfinite(res.values()))


def test_event_budget_error_carries_the_last_good_state():
    sim = gearlib.Simulator(chatter(), max_events=6, dt=5e-4)
    with pytest.raises(EventBudgetError) as info:
        sim.run(1.5)
    err = info.value
    assert err.state is not None and err.state["J1.w"] == pytest.approx(err.result["J1.w"][-1])


@pytest.fixture
def failing_systems():
    """Two systems that fail, registered for the command line for one test."""
    from gearlib import registry
    registry.systems()  # load the real ones first
    specs = [
        registry.SystemSpec(
            name="fz_chatter", description="CoupledClutches with an event budget of 6",
            build=chatter, simulator_options={"max_events": 6, "dt": 5e-4},
            scenarios={"default": registry.Scenario(
                "chatter", "1.5 s", lambda sim, params: sim.run(1.5, params=params))},
            default_scenario="default"),
        registry.SystemSpec(
            name="fz_runaway", description="a torque growing with w^2",
            build=runaway, simulator_options={"dt": 1e-3, "max_steps": 2000},
            scenarios={"default": registry.Scenario(
                "runaway", "2 s", lambda sim, params: sim.run(2.0, params=params))},
            default_scenario="default"),
    ]
    for s in specs:
        registry.register(s)
    yield
    for s in specs:
        registry._SYSTEMS.pop(s.name, None)


def _last_time(csv_path):
    rows = [ln.split(",") for ln in csv_path.read_text().splitlines()]
    assert rows[0][0] == "time_s"
    return float(rows[-1][0]), rows[0]


def test_cli_writes_partial_results_and_a_note_when_the_event_budget_runs_out(tmp_path,
                                                                              failing_systems):
    out = tmp_path / "out"
    rc, stdout, err = cli("run", "fz_chatter", "--out", str(out))
    assert rc == 1 and not stdout
    assert err.startswith("error: event budget of 6 mode switches exhausted at t = ")
    assert "clutch1 chatters" in err
    for kind, name in (("csv", "chatter.csv"), ("events", "chatter_events.csv"),
                       ("png", "chatter.png"), ("note", "chatter_FAILED.txt")):
        assert f"partial {kind}: {out / name}" in err
        assert (out / name).stat().st_size > 0
    t_last, header = _last_time(out / "chatter.csv")
    assert "J1.w [rad/s]" in header and "clutch1.mode" in header
    events = (out / "chatter_events.csv").read_text().splitlines()
    assert events[0] == "time_s,component,from_mode,to_mode,from_mode_name,to_mode_name"
    assert len(events) == 1 + 7
    assert float(events[-1].split(",")[0]) == pytest.approx(t_last)
    note = (out / "chatter_FAILED.txt").read_text()
    assert note.startswith("event budget of 6 mode switches exhausted")
    m = re.search(r"^failed at t = (\S+) s \(last good time\)$", note, re.M)
    assert m and float(m.group(1)) == pytest.approx(t_last, rel=1e-11)
    assert re.search(r"^mode: \[clutch1=\w+, clutch2=\w+, clutch3=\w+\]$", note, re.M)
    assert "hold the results up to t = " in note
    m = re.search(r"^  J1\.w += (\S+)$", note, re.M)
    assert m and float(m.group(1)) == pytest.approx(
        float(_column(out / "chatter.csv", "J1.w")[-1]), rel=1e-12)


def _column(csv_path, name):
    lines = csv_path.read_text().splitlines()
    k = [h.split(" [")[0] for h in lines[0].split(",")].index(name)
    return [ln.split(",")[k] for ln in lines[1:]]


def test_cli_writes_partial_results_and_a_note_when_integration_fails(tmp_path, failing_systems):
    out = tmp_path / "out"
    rc, stdout, err = cli("run", "fz_runaway", "--out", str(out))
    assert rc == 1 and not stdout
    assert "error: integration failed in mode [clutch=backward] at t = 0." in err
    assert f"partial note: {out / 'runaway_FAILED.txt'}" in err
    t_last, _ = _last_time(out / "runaway.csv")
    assert 0.5 < t_last < 1.0
    note = (out / "runaway_FAILED.txt").read_text()
    assert note.startswith("integration failed in mode [clutch=")
    assert re.search(r"^last good state \(t = 0\.\d+ s\):$", note, re.M)
    w = re.search(r"^  J1\.w += (\S+)$", note, re.M)
    assert w and float(w.group(1)) > 10.0
    assert float(w.group(1)) == pytest.approx(float(_column(out / "runaway.csv", "J1.w")[-1]))


def test_invariant_nominal_that_is_no_finite_positive_number():
    """An invariant's ``nominal`` scales its event tolerance: NaN (``float()`` of a missing
    value), a symbol, zero or a negative size is an error naming the component, the invariant
    and the mode, when the model is built."""
    def model(nominal):
        class OddClutch(Clutch):
            def modes(self):
                ms = super().modes()
                ms.modes[FORWARD].invariants[0].nominal = nominal
                return ms

        m = Model("odd")
        m.J1 = Inertia(J=1.0, phi0=0.0, w0=1.0)
        m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
        m.c = OddClutch(mu_k=0.5, cgeo=1.0, fn_max=10.0)
        m.f = Constant(k=1.0)
        chain(m, m.J1, m.c, m.J2)
        m.connect(m.f.y, m.c.f_normalized)
        return m

    for bad in (float("nan"), 0.0, -1.0, float("inf"), casadi.SX.sym("w_nominal")):
        with fails(ModelError, r"Clutch 'c'", r"invariant '[^']+' of mode 'forward' has nominal",
                   r"must be a finite positive number"):
            gearlib.Simulator(model(bad))
    assert gearlib.Simulator(model(2.0)).run(0.5).complete


def test_a_coefficient_that_varies_with_the_state():
    """``y (2 + u) = 1`` is linear in ``y`` with a coefficient that depends on the state ``u``:
    solved along the motion (``y = 1 / (2 + u)``), and where the coefficient vanishes the run
    stops with a SimulationError at that time, keeping the results so far."""
    class Hyperbola(Component):
        y = gearlib.Variable("1", "y")
        u = gearlib.Variable("1", "u", start=0.0)
        rate = Parameter(1.0, "1/s", "du/dt")

        def equations(self):
            return [der(self.u) == self.rate, self.y * (2 + self.u) == 1]

    m = Model("hyperbola")
    m.h = Hyperbola()
    res = gearlib.simulate(m, 1.0, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res["h.y"], 1.0 / (2.0 + res.time), rtol=1e-9)
    with pytest.raises(SimulationError) as info:
        gearlib.simulate(m, 3.0, params={"h.rate": -1.0})
    assert info.value.time == pytest.approx(2.0, abs=1e-3)
    assert info.value.result is not None and info.value.result.time[-1] > 1.9


def test_planetary_with_a_member_left_open():
    """An open member of a planetary set carries no torque, so the set would transmit none:
    each of sun, carrier and ring must be connected, and the error names the one left open."""
    from gearlib.components.rotational import IdealPlanetary
    for open_member in ("sun", "carrier", "ring"):
        m = Model("planetary")
        m.pg = IdealPlanetary(ratio=2.0)
        for k, member in enumerate(("sun", "carrier", "ring")):
            if member != open_member:
                setattr(m, f"J{k}", Inertia(J=0.1))
                m.connect(getattr(m.pg, member), getattr(m, f"J{k}").flange_a)
        with fails(ConnectorError, rf"'pg\.{open_member}' \(.*\) must be connected"):
            gearlib.Simulator(m)


def test_lossy_gear_and_bearing_friction_tables():
    """Loss and friction tables are checked when the component is built, naming it and what is
    wrong: rows of the wrong length, speeds that do not start at 0 or do not increase,
    efficiencies outside (0, 1], negative friction torques."""
    from gearlib.components.friction import BearingFriction
    from gearlib.components.lossy_gear import LossyGear
    bad_gear = {
        "rows of five": [(0, 0.9, 0.9, 0)],
        "start at 0 and increase": [(0.5, 0.9, 0.9, 0, 0)],
        r"efficiencies eta_mf1, eta_mf2 must be in \(0, 1\]": [(0, 1.2, 0.9, 0, 0)],
        "bearing friction torques": [(0, 0.9, 0.9, -1, 0)],
    }
    for why, table in bad_gear.items():
        with fails(ParameterError, r"LossyGear 'g'", why):
            LossyGear("g", ratio=2.0, loss_table=table)
    for table in ([(1.0, 0.5)], [(0, 0.5), (0, 1.0)], [(0, -0.5)], "0.5"):
        with fails(ParameterError, r"BearingFriction 'b'", r"tau_pos must be rows \(w, tau\)"):
            BearingFriction("b", tau_pos=table)


def test_sensitivity_requests_that_cannot_be_answered(tmp_path):
    """A misspelt --wrt name, an unwritable --json file (both before anything runs, rc 2 with
    the message), and functionals outside the run or over an empty window (a value after the
    end is unknown, not 0)."""
    from gearlib.sensitivity import Sensitivity, at, integral
    from test_friction import two_inertias
    rc, _, err = cli("sensitivity", "coupled_clutches", "--of", "J4.w@1.0", "--wrt", "J1.j")
    assert rc == 2 and "--wrt 'J1.j': not a free parameter" in err and "J1.J" in err
    rc, _, err = cli("sensitivity", "coupled_clutches", "--of", "J4.w@1.0", "--wrt", "J1.J",
                     "--json", str(tmp_path / "missing" / "d.json"))
    assert rc == 2 and "does not exist or is not writable" in err
    sim = gearlib.Simulator(two_inertias())
    res = sim.run(3.0, tape=True)
    with fails(GearlibError, r"J2\.w@5", r"the time 5 s is outside the run \(0 to 3 s\)"):
        Sensitivity(sim, res, [at("J2.w", 5.0)], ["J2.J"]).run()
    with fails(GearlibError, r"the time -1 s is outside the run"):
        Sensitivity(sim, res, [integral("J2.w", -1.0, 2.0)], ["J2.J"]).run()
    with fails(GearlibError, r"the window \[2, 1\] s is empty"):
        Sensitivity(sim, res, [integral("J2.w", 2.0, 1.0)], ["J2.J"]).run()

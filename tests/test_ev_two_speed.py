"""The Chariot gearbox driving a rover's wheel pod (systems/ev_two_speed.py): the launch in low
gear, the upshift, the steady speeds the gear ratios give, and the energy audit."""
import numpy as np
import pytest

import gearlib
from gearlib.components.friction import STUCK
from gearlib.systems import ev_two_speed as ev
from gearlib.systems.chariot.parameters import chariot_parameters
from energy import audit  # tests/energy.py


@pytest.fixture(scope="module")
def launch():
    sim = gearlib.Simulator(ev.build(), rtol=1e-9, atol=1e-11, dt=1e-3, energy=True)
    res = ev.run(sim, t_end=40.0)
    assert res.complete, res.message
    return res


def test_the_rover_reaches_the_high_gear_speed(launch):
    """In high gear the rover runs at w_motor (Z1/Z2) r (the bull gear's reduction only; the
    pod's ratio is -1): at the set point about 12 mph, the paper's top speed. The high clutch
    has locked and the low one is released; as the speed loop settles, the shafts' twist rates
    vanish and the ratio holds to 1e-4."""
    res = launch
    p = chariot_parameters({})
    r = ev.POD["wheel.radius"][0]
    v_set = p["Omega_set"] * p["Z1"] / p["Z2"] * r
    assert v_set / ev.MPH == pytest.approx(12.0, rel=0.03)
    assert res["clutch_high.mode"][-1] == STUCK and res["clutch_low.mode"][-1] != STUCK
    end = res.time > 35.0
    v_kin = res["motor1.rotor.w"][end] * p["Z1"] / p["Z2"] * r
    np.testing.assert_allclose(res["rover.v"][end], v_kin, rtol=1e-4)
    np.testing.assert_allclose(res["rover.v"][end], v_set, rtol=0.02)


def test_launch_in_low_gear_then_the_upshift(launch):
    """From rest the rover accelerates in low gear (the low clutch stuck throughout the
    launch); the high clutch slides from the upshift at T_SHIFT until the rover's speed has
    risen Z4 Z6 / (Z3 Z5) = 4.1 times, where it locks."""
    res = launch
    p = chariot_parameters({})
    before = res.time < ev.T_SHIFT
    assert np.all(res["clutch_low.mode"][before] == STUCK)
    assert abs(res["rover.v"][0]) < 1e-12 and res["rover.v"][before][-1] > 1.0
    lock = next(e.time for e in res.events if e.component == "clutch_high" and e.to_mode == STUCK)
    v_lock = np.interp(lock, res.time, res["rover.v"])
    v_shift = np.interp(ev.T_SHIFT, res.time, res["rover.v"])
    step = p["Z4"] * p["Z6"] / (p["Z3"] * p["Z5"])
    assert v_lock / v_shift == pytest.approx(step, rel=0.1)


def test_energy_audit_across_the_launch_and_the_shift(launch):
    res = launch
    residual, scale = audit(res)
    assert residual <= 1e-6 * scale


@pytest.mark.parametrize("system", ["chariot", "ev_two_speed", "simpson"])
def test_every_parameter_states_its_source(system, capsys):
    """``gearlib params`` gives every parameter that has a value a source (Table/Eq., the
    paper's text, or "assumed" with the reason)."""
    import json
    from gearlib.cli import main as cli_main
    assert cli_main(["params", system, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    unsourced = [r["name"] for r in rows if r["value"] is not None and not r["source"]]
    assert not unsourced


def test_ev_two_speed_runs_from_the_command_line(tmp_path):
    from gearlib.cli import main as cli_main
    assert cli_main(["run", "ev_two_speed", "--out", str(tmp_path)]) == 0
    for suffix in (".csv", ".png", "_events.csv"):
        assert (tmp_path / f"launch_upshift{suffix}").stat().st_size > 0


def test_the_slipping_high_clutch_heats_its_pack(launch):
    """The pack's heat balance: C (T - T0) = int loss dt - int G (T - T_housing) dt, the loss
    being the clutch's slip power tau w_rel (trapezoids on the 1-ms output grid: 1e-4 of the
    heat, and 5e-3 J, 1e-6 of the high clutch's 5 kJ, for the low clutch's brief stick-slip at
    the shift). The high clutch slips for most of the upshift and heats by tens of K; the low
    one, stuck until the shift and then released, hardly heats."""
    res = launch
    t = res.time
    for c, rise in (("clutch_high", (5.0, 60.0)), ("clutch_low", (0.0, 1.0))):
        C, T0 = ev.POD[f"{c}_pack.C"][0], ev.POD[f"{c}_pack.T0"][0]
        G, Th = ev.POD[f"{c}_cooling.G"][0], ev.POD["housing_T.T"][0]
        T = res[f"{c}_pack.T"]
        loss = res[f"{c}.tau"] * res[f"{c}.w_rel"]
        heat_in = np.trapezoid(loss, t) - np.trapezoid(G * (T - Th), t)
        assert C * (T[-1] - T0) == pytest.approx(heat_in, rel=1e-4, abs=5e-3)
        assert rise[0] <= T.max() - T0 <= rise[1], c

"""The Simpson three-speed automatic (systems/simpson.py): each gear's ratio from the tooth
counts, the freewheel's overrun, the energy audit across every event, and the CLI."""
import json

import numpy as np
import pytest

import gearlib
from gearlib.cli import main as cli_main
from gearlib.components.friction import FORWARD, STUCK
from gearlib.systems import simpson
from energy import audit  # tests/energy.py

RTOL, ATOL = 1e-9, 1e-11


@pytest.fixture(scope="module")
def upshifts():
    sim = gearlib.Simulator(simpson.build(), rtol=RTOL, atol=ATOL, dt=1e-3, energy=True)
    res = sim.run(simpson.T_END)
    assert res.complete, res.message
    return res


def test_each_gear_ratio_follows_the_tooth_counts(upshifts):
    """With R = z_ring / z_sun: first (1 + 2R)/R, second (1 + R)/R, third 1, wherever the
    gear's elements hold (first: c1 and the freewheel stuck; second: c1 and the band; third:
    c1 and c2), to 1e-9; each gear is held for a second or more."""
    res = upshifts
    R = simpson.Z_RING / simpson.Z_SUN
    closed = {1: (1 + 2 * R) / R, 2: (1 + R) / R, 3: 1.0}
    assert closed == pytest.approx(simpson.GEARS, rel=1e-15)
    # the parameters' stated source: the tooth counts give the TorqueFlite's 2.45 / 1.45 / 1.00
    assert (closed[1], closed[2]) == pytest.approx((2.45, 1.45), rel=1e-12)
    holding = {1: ("c1", "f1"), 2: ("c1", "b1"), 3: ("c1", "c2")}
    ratio = res["engine.w"] / np.where(res["output.w"] == 0, np.nan, res["output.w"])
    for gear, elements in holding.items():
        held = np.all([res[f"{e}.mode"] == STUCK for e in elements], axis=0)
        others = [e for e in ("c2", "b1") if e not in elements]
        held &= np.all([res[f"{e}.mode"] != STUCK for e in others], axis=0) & (res.time > 0.9)
        assert np.ptp(res.time[held]) > 1.0, gear
        np.testing.assert_allclose(ratio[held], closed[gear], rtol=1e-9)


def test_the_freewheel_overruns_in_second_and_third(upshifts):
    """With the sun held (second gear) the rear carrier turns forward at R / (1 + R) of the
    output speed (Willis, rear set), so the one-way clutch overruns and carries no torque."""
    res = upshifts
    R = simpson.Z_RING / simpson.Z_SUN
    second = (res["b1.mode"] == STUCK) & (res["c1.mode"] == STUCK)
    assert np.all(res["f1.mode"][second] == FORWARD)
    np.testing.assert_allclose(res["rear_carrier.w"][second],
                               R / (1 + R) * res["output.w"][second], rtol=1e-9)
    assert np.max(np.abs(res["f1.tau"][second])) == 0.0
    third = (res["c2.mode"] == STUCK) & (res["c1.mode"] == STUCK)
    assert np.all(res["f1.mode"][third] == FORWARD)
    np.testing.assert_allclose(res["rear_carrier.w"][third], res["output.w"][third], rtol=1e-9)


def test_shift_sequence_and_energy_audit(upshifts):
    """The launch closes c1, the band's application makes the freewheel overrun (the 1-2
    shift needs no release), the band's release hands over to c2 (2-3); the energy audit
    E - E0 = supplied - dissipated closes to 1e-6 of the throughput across all events."""
    res = upshifts
    first = {}
    for e in res.events:
        first.setdefault((e.component, e.to_mode), e.time)
    assert first[("c1", STUCK)] < 4.0
    assert 4.0 < first[("b1", STUCK)] < 4.5
    assert 4.0 < min(e.time for e in res.events if e.component == "f1" and e.time > 3.9) \
        < first[("b1", STUCK)]
    assert 8.0 < first[("c2", STUCK)] < 8.5
    residual, scale = audit(res)
    assert residual <= 1e-6 * scale
    assert np.all(np.diff(res["energy.dissipated"]) >= -1e-6 * scale)


def test_simpson_params_and_run_from_the_command_line(tmp_path, capsys):
    """``gearlib params simpson`` lists every parameter with a unit and a source;
    ``gearlib run simpson`` writes the CSV, events and figure."""
    assert cli_main(["params", "simpson", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    for name, (value, unit, source) in simpson.PARAMETERS.items():
        assert rows[name]["value"] == pytest.approx(value, rel=1e-12), name
        assert rows[name]["unit"] == unit and rows[name]["source"] == source
        assert source.startswith("assumed: ")
    unsourced = [n for n, r in rows.items() if r["value"] is not None and not r["source"]]
    assert not unsourced, unsourced  # every parameter that has a value states its source
    assert cli_main(["run", "simpson", "--out", str(tmp_path)]) == 0
    for suffix in (".csv", ".png", "_events.csv"):
        assert (tmp_path / f"upshifts{suffix}").stat().st_size > 0

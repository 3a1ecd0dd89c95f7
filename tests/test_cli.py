"""The command line and the Results output helpers (issue 2).

- ``gearlib list`` names every registered system and its scenarios;
- ``gearlib params SYSTEM --json`` is valid JSON listing each settable parameter with its unit;
- ``gearlib run two_stage --out DIR`` writes ``DIR/step.csv`` (``time_s`` then the documented
  columns), ``step_events.csv`` and ``step.png``, and the CSV holds the values of a direct
  ``gearlib.simulate`` of the same model, with and without a ``--set`` override;
- ``Results.to_csv``, ``Results.plot`` (Agg backend) and ``Results.unit``.
"""
import csv
import json
import os

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import gearlib  # noqa: E402
from gearlib.cli import main as cli_main  # noqa: E402
from gearlib.registry import systems  # noqa: E402
from gearlib.systems import example  # noqa: E402
from gearlib.units import convert  # noqa: E402

from test_friction import two_inertias  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _read_csv(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


# ---- gearlib list / params -------------------------------------------------------------------
def test_list_names_every_registered_system_and_scenario(capsys):
    assert cli_main(["list"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    listed = {ln.split(":")[0] for ln in lines if not ln.startswith(" ")}
    registered = systems()
    assert listed == set(registered)
    assert {"two_stage", "chariot", "coupled_clutches", "friction"} <= listed
    # each system's scenarios follow its line, the default one marked
    for name, spec in registered.items():
        start = next(k for k, ln in enumerate(lines) if ln.startswith(f"{name}: "))
        block = []
        for ln in lines[start + 1:]:
            if not ln.startswith(" "):
                break
            block.append(ln.strip())
        names = [b.split()[1].rstrip(":") for b in block]
        assert names == list(spec.scenarios)
        for b in block:
            assert b.startswith("--scenario ")
            default = spec.default_scenario or next(iter(spec.scenarios))
            assert ("(default)" in b) == (b.split()[1].rstrip(":") == default)
    chariot = lines[next(k for k, ln in enumerate(lines) if ln.startswith("chariot: ")):]
    assert any(ln.strip().startswith("--scenario upshift (default)") for ln in chariot[:3])
    assert any(ln.strip().startswith("--scenario downshift") for ln in chariot[:3])


def test_params_json_lists_parameters_with_units(capsys):
    assert cli_main(["params", "two_stage", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by_name = {r["name"]: r for r in rows}
    assert len(by_name) == len(rows)
    for r in rows:
        assert set(r) == {"name", "value", "unit", "description", "source", "settable",
                          "not_settable_because"}
        assert r["settable"] == (r["not_settable_because"] == "")
    assert by_name["load.J"]["value"] == 0.5 and by_name["load.J"]["unit"] == "kg.m2"
    assert by_name["shaft1.c"]["value"] == 5e3 and by_name["shaft1.c"]["unit"] == "N.m/rad"
    assert by_name["gear2.ratio"]["value"] == 3.0
    assert by_name["drive.start_time"]["unit"] == "s"
    # the Chariot's table parameters carry their unit and source: the load setting of Table III
    assert cli_main(["params", "chariot", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    TL = rows["T_Lset"]
    assert TL["unit"] == "N.m" and "Table III" in TL["source"]
    assert TL["value"] == pytest.approx(360.0 * 4.4482216152605 * 0.0254, rel=1e-12)


def test_params_names_are_what_set_accepts(capsys, tmp_path):
    """Every name ``params`` lists is accepted by ``--set`` with its listed unit."""
    from gearlib.settings import parse_sets
    from gearlib.flatten import FlatSystem
    assert cli_main(["params", "two_stage", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    flat = FlatSystem(example.build())
    items = [f"{r['name']}={r['value']!r}[{r['unit']}]" for r in rows if r["value"] is not None]
    parsed = parse_sets(items, flat)
    assert parsed == {r["name"]: r["value"] for r in rows if r["value"] is not None}
    assert parse_sets(["load.J=5000[g.m2]"], flat) == {"load.J": pytest.approx(5.0)}


# ---- gearlib run two_stage -------------------------------------------------------------------
@pytest.mark.parametrize("sets", [[], ["drive.height=2"]])
def test_run_two_stage_writes_csv_events_png_matching_simulate(tmp_path, capsys, sets):
    out = str(tmp_path / "out")
    argv = ["run", "two_stage", "--out", out]
    for s in sets:
        argv += ["--set", s]
    assert cli_main(argv) == 0
    printed = capsys.readouterr().out
    for f in ("step.csv", "step_events.csv", "step.png"):
        assert os.path.join(out, f) in printed
    header, data = _read_csv(os.path.join(out, "step.csv"))
    assert header == ["time_s"] + example.COLUMNS
    with open(os.path.join(out, "step_events.csv")) as fh:
        assert list(csv.reader(fh)) == [["time_s", "component", "from_mode", "to_mode"]]
    with open(os.path.join(out, "step.png"), "rb") as fh:
        png = fh.read()
    assert png.startswith(PNG_MAGIC) and len(png) > 10_000

    params = {"drive.height": 2.0} if sets else None
    res = gearlib.simulate(example.build(), 2.0, params=params)
    t = data[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.0)
    np.testing.assert_array_equal(t, res.time)
    for k, c in enumerate(example.COLUMNS, start=1):
        scale = np.max(np.abs(res[c]))
        assert scale > 0
        np.testing.assert_allclose(data[:, k], res[c], rtol=0, atol=1e-12 * scale, err_msg=c)
    # the step: nothing moves before 0.1 s, everything turns forward after
    before = t < 0.1
    assert np.all(data[before, 1:] == 0.0)
    assert np.all(data[-1, 1:4] > 0)
    if sets:
        # the drivetrain is linear and starts at rest: twice the torque step, twice the
        # speeds, to the global integration error (~1e-6 of the scale at rtol = 1e-8; the shaft
        # torques, small differences of large absolute angles, are only good to ~1e-4 there)
        base = gearlib.simulate(example.build(), 2.0)
        np.testing.assert_array_equal(base.time, t)
        for k, c in enumerate(example.COLUMNS[:3], start=1):
            np.testing.assert_allclose(data[:, k], 2.0 * base[c], rtol=0,
                                       atol=1e-5 * np.max(np.abs(data[:, k])), err_msg=c)


def test_run_unknown_set_name_is_an_error_before_running(tmp_path, capsys):
    out = str(tmp_path / "out")
    assert cli_main(["run", "two_stage", "--set", "load.JJ=1", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "load.JJ" in err and "load.J" in err
    assert not os.path.exists(os.path.join(out, "step.csv"))


# ---- Results.to_csv / plot / unit ------------------------------------------------------------
@pytest.fixture(scope="module")
def clutch_result():
    """Two inertias and a clutch: one lock-up event, so the results carry a mode column."""
    return gearlib.simulate(two_inertias(peak=1.0), 2.0)


def test_to_csv_default_columns_round_trip(clutch_result, tmp_path):
    res = clutch_result
    path = res.to_csv(str(tmp_path / "sub" / "all.csv"))
    header, data = _read_csv(path)
    assert header[0] == "time_s"
    assert header[1:] == res.signals()
    assert "c.mode" in header and "J1.w" in header and "c.tau" in header
    np.testing.assert_array_equal(data[:, 0], res.time)
    for k, name in enumerate(header[1:], start=1):
        np.testing.assert_array_equal(data[:, k], res[name], err_msg=name)
    # the event instant appears twice (before and after the lock) with the mode codes of MSL
    (ev,) = res.events
    rows = np.nonzero(data[:, 0] == ev.time)[0]
    assert len(rows) == 2
    mode = data[rows, header.index("c.mode")]
    assert list(mode) == [ev.from_mode, ev.to_mode] == [-1, 0]


def test_to_csv_selected_columns_and_header_units(clutch_result, tmp_path):
    res = clutch_result
    path = res.to_csv(str(tmp_path / "sel.csv"), columns=["J2.w", "c.mode"])
    header, data = _read_csv(path)
    assert header == ["time_s", "J2.w", "c.mode"]
    np.testing.assert_array_equal(data[:, 1], res["J2.w"])
    path = res.to_csv(str(tmp_path / "units.csv"), columns=["J2.w", "c.tau", "c.mode"],
                      header_units=True)
    header, data = _read_csv(path)
    assert header == ["time_s", "J2.w [rad/s]", "c.tau [N.m]", "c.mode"]
    np.testing.assert_array_equal(data[:, 2], res["c.tau"])
    with pytest.raises(KeyError, match="J2.w"):
        res.to_csv(str(tmp_path / "bad.csv"), columns=["J2.ww"])


def test_signals_evaluated_a_column_at_a_time_equal_those_evaluated_whole(monkeypatch, tmp_path):
    """Large results evaluate each signal when it is asked for, a mode and a chunk of rows at a
    time (the recorded samples stay the only full-length data): the values are the same to the
    bit as the whole evaluation's, through a CSV written in chunks and through pickling."""
    import pickle
    import gearlib.results as results
    import gearlib.samples as samples
    sim = gearlib.Simulator(two_inertias(peak=1.0), energy=True)
    whole = sim.run(2.0)
    monkeypatch.setattr(results, "EAGER_VALUES", 10)
    monkeypatch.setattr(samples, "CHUNK_ROWS", 97)  # chunks that split blocks and modes
    monkeypatch.setattr(results, "_CSV_ROWS", 31)
    lazy = sim.run(2.0)
    assert lazy.signals() == whole.signals()
    assert lazy["J1.w"] is lazy["J1.w"]  # evaluated once, kept
    assert lazy._matrix is None and len(lazy._columns) == 1
    for name in whole.signals():
        np.testing.assert_array_equal(lazy[name], whole[name], err_msg=name)
    header, data = _read_csv(lazy.to_csv(str(tmp_path / "lazy.csv")))
    for k, name in enumerate(header[1:], start=1):
        np.testing.assert_array_equal(data[:, k], whole[name], err_msg=name)
    fresh = sim.run(2.0)
    copy = pickle.loads(pickle.dumps(fresh))
    np.testing.assert_array_equal(copy.values(), whole.values())


def test_csv_writes_non_finite_values_as_python_does(tmp_path):
    res = gearlib.simulate(two_inertias(peak=1.0), 2.0)
    y = np.full(len(res.time), 1.5)
    y[1], y[2], y[3] = np.nan, np.inf, -np.inf
    res.add_signal("odd", y)
    header, data = _read_csv(res.to_csv(str(tmp_path / "odd.csv"), columns=["odd", "c.mode"]))
    np.testing.assert_array_equal(data[:, 1], y)
    with open(tmp_path / "odd.csv") as fh:
        lines = fh.read().splitlines()
    assert lines[2].split(",")[1] == "nan" and lines[3].split(",")[1] == "inf"
    assert lines[1].split(",")[2] in ("-1", "0")  # mode codes stay integers


def test_unit_of_signals(clutch_result):
    res = clutch_result
    assert res.unit("J1.w") == "rad/s"
    assert res.unit("J1.phi") == "rad"
    assert res.unit("c.tau") == "N.m"
    assert res.unit("c.fn") == "N"
    assert res.unit("nonexistent") == ""
    # a derived signal keeps the unit it was given, and converts like it says
    res.add_signal("J1.w_rpm", res["J1.w"] * convert(1.0, "rad/s", "rpm"), "rpm", "J1 speed")
    assert res.unit("J1.w_rpm") == "rpm"
    assert res["J1.w_rpm"][0] == pytest.approx(10.0 * 60.0 / (2.0 * np.pi), rel=1e-14)
    assert convert(res["J1.w_rpm"][-1], res.unit("J1.w_rpm"), res.unit("J1.w")) == \
        pytest.approx(res.final("J1.w"), rel=1e-14)


def test_plot_returns_a_figure_with_the_signals_and_units(clutch_result, tmp_path):
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure
    res = clutch_result
    assert matplotlib.get_backend().lower() == "agg"
    fig = res.plot("J1.w", "J2.w", "c.mode")
    try:
        assert isinstance(fig, Figure)
        axes = fig.axes
        assert len(axes) == 3
        for ax, name in zip(axes, ["J1.w", "J2.w", "c.mode"], strict=True):
            (line,) = ax.get_lines()
            x, y = line.get_data()
            np.testing.assert_array_equal(x, res.time)
            np.testing.assert_array_equal(y, res[name])
        assert axes[0].get_ylabel() == "J1.w [rad/s]"
        assert axes[-1].get_xlabel() == "time [s]"
        path = str(tmp_path / "plot.png")
        fig.savefig(path)
        with open(path, "rb") as fh:
            assert fh.read(8) == PNG_MAGIC
    finally:
        plt.close(fig)
    # on a given axis: all signals on it
    fig, ax = plt.subplots()
    try:
        assert res.plot("J1.w", "J2.w", ax=ax) is fig
        assert len(ax.get_lines()) == 2
    finally:
        plt.close(fig)


def test_readme_example_runs_and_locks_up():
    """The README's Python example, executed as written: the clutch slides from 0.1 s and locks,
    and the load then turns at the motor's speed over the gear ratio."""
    import pathlib
    import re
    text = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) <= 15
    ns = {}
    exec(compile(code, "README.md", "exec"), ns)
    res = ns["res"]
    ev = [(e.component, e.from_mode, e.to_mode) for e in res.events]
    assert ev[:2] == [("clutch", 2, -1), ("clutch", -1, 0)] and res.events[0].time == 0.1
    assert res["clutch.mode"][-1] == 0
    # stuck: disk and motor turn together; the load follows through the gear and the shaft
    assert abs(res["disk.w"][-1] - res["motor.w"][-1]) < 1e-9 * abs(res["motor.w"][-1])
    assert abs(res["load.w"][-1] * -3.5 - res["motor.w"][-1]) < 0.05 * abs(res["motor.w"][-1])

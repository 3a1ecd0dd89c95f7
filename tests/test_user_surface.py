"""What a user touches: every subcommand's help, user mistakes (a message, exit code 2,
nothing written), the run options (--t-end, --dt, --signals, a model file), expressions of
signals in the results and as sensitivity outputs, the result files (units, column notes,
named modes), and readable plots."""
import csv
import json
import os
import textwrap
import warnings

import numpy as np
import pytest

import gearlib
from gearlib.cli import build_parser, main
from gearlib.sensitivity import sensitivity

from test_friction import two_inertias

J1, J2, W0, T = 1.0, 2.0, 10.0, 5.0  # two_inertias(): friction torque mu fn = 0.5 * 10 N m
T_LOCK = W0 * J1 * J2 / (T * (J1 + J2))  # 1.333 s

MODEL_FILE = textwrap.dedent("""
    from gearlib import Model
    from gearlib.components.blocks import Constant
    from gearlib.components.friction import Clutch
    from gearlib.components.rotational import Inertia

    def build():
        m = Model("lockup")
        m.J1 = Inertia(J=1.0, phi0=0.0, w0=10.0)
        m.J2 = Inertia(J=2.0, phi0=0.0, w0=0.0)
        m.c = Clutch(mu_k=0.5, cgeo=1.0, fn_max=10.0, peak=1.1)
        m.f = Constant(k=1.0)
        m.connect(m.J1.flange_b, m.c.flange_a)
        m.connect(m.c.flange_b, m.J2.flange_a)
        m.connect(m.f.y, m.c.f_normalized)
        return m

    def not_a_model():
        return 42

    def broken():
        m = Model("broken")
        m.J = Inertia(J=1.0)
        m.connect(m.J.flange_b, m.nothing.flange_a)
        return m

    def typo():
        return Modle("typo")
""")


@pytest.fixture
def model_file(tmp_path):
    path = tmp_path / "lockup_model.py"
    path.write_text(MODEL_FILE)
    return str(path)


def _run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _csv(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


# ---- help ----------------------------------------------------------------------------------
def _subparsers():
    p = build_parser()
    action = next(a for a in p._actions if a.dest == "command")
    return action.choices


@pytest.mark.parametrize("command", ["list", "params", "run", "sensitivity", "optimise",
                                     "calibrate"])
def test_every_subcommand_documents_its_arguments_with_examples(command, capsys):
    sub = _subparsers()[command]
    undocumented = [a.dest for a in sub._actions if a.dest != "help" and not a.help]
    assert not undocumented
    with pytest.raises(SystemExit) as stop:
        main([command, "--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text and f"gearlib {command}" in text.split("examples:")[1]


def test_optimise_help_lists_the_objectives_with_units(capsys):
    with pytest.raises(SystemExit):
        main(["optimise", "--help"])
    text = capsys.readouterr().out
    for name, unit in (("smoothness", "[N2.m2.s]"), ("energy", "[J]"), ("duration", "[s]")):
        assert name in text and unit in text


# ---- user mistakes: a message naming what is wrong, exit code 2, nothing written -----------
TYPO_LINE = next(k + 1 for k, ln in enumerate(MODEL_FILE.splitlines()) if "Modle(" in ln)
MISTAKES = [
    (["run", "chariott"], "unknown system 'chariott'; did you mean chariot?"),
    (["run", "chariot", "--scenario", "upshfit"], "no scenario 'upshfit'; did you mean upshift?"),
    (["run", "chariot", "--set", "h_ef=1e-3"], "unknown parameter 'h_ef'; did you mean h_eff?"),
    (["run", "chariot", "--set", "J_L=96[kg]"], "J_L=96[kg]"),
    (["run", "chariot", "--set", "J_L=-1"], "computed from J_L"),
    (["run", "chariot", "--set", "t_ramp=0"], "computed from t_shift, t_ramp"),
    (["run", "chariot", "--set", "load.w0=-10"], "starts from the steady state"),
    (["run", "chariot", "--t-end", "-1"], "--t-end -1"),
    (["run", "chariot", "--dt", "0"], "--dt 0"),
    (["run", "chariot", "--rtol", "1"], "--rtol 1"),
    (["run", "coupled_clutches", "--t-end", "0.2", "--signals", "J9*.w"], "'J9*.w': no signal"),
    (["run", "coupled_clutches", "--t-end", "0.2", "--signals", "p=J1.w*nosuch"], "nosuch"),
    (["run", "MODEL:build"], "a model file has no scenario that sets the end of the run"),
    (["run", "MODEL:build_it", "--t-end", "1"], "no function 'build_it'; did you mean build?"),
    (["run", "MODEL:not_a_model", "--t-end", "1"], "returned int, not a gearlib.Model"),
    (["run", "nothere.py:build", "--t-end", "1"], "no such file"),
    (["run", "MODEL:broken", "--t-end", "1"], "has no port, parameter, variable or component "
                                              "'nothing'"),
    (["run", "MODEL:typo", "--t-end", "1"],
     f"typo() failed, line {TYPO_LINE}: NameError: name 'Modle'"),
    (["params", "chariott"], "did you mean chariot?"),
    (["sensitivity", "coupled_clutches", "--of", "J1.w@60", "--wrt", "J1.J"],
     "outside the run (0 to 1.5 s)"),
    (["sensitivity", "coupled_clutches", "--of", "int:J1.w@1:0.5", "--wrt", "J1.J"],
     "is empty"),
    (["sensitivity", "coupled_clutches", "--of", "J1.w@1", "--wrt", "J1.j"],
     "did you mean J1.J"),
    (["sensitivity", "coupled_clutches", "--of", "J1.w@1", "--wrt", "J1.J", "--json",
      "/nonexistent/d.json"], "does not exist or is not writable"),
    (["sensitivity", "coupled_clutches", "--of", "J1.w+@1", "--wrt", "J1.J"], "cannot be read"),
    (["optimise", "chariot", "--objective", "comfort"], "unknown objective 'comfort'"),
    (["optimise", "chariot", "--objective", "energy", "--knots", "1"], "--knots 1"),
    (["optimise", "chariot", "--objective", "energy", "--deadline", "-2"], "--deadline -2"),
    (["optimise", "coupled_clutches", "--objective", "energy"], "has no schedule optimisation"),
    (["calibrate", "chariot", "--params", "h_ef"], "'h_ef' is not a parameter of the Chariot "
                                                    "model; did you mean h_eff?"),
    (["calibrate", "chariot", "--params", "load.w0"], "cannot be fitted"),
    (["calibrate", "chariot", "--targets", "7"], "--targets 7: give indices 0-3"),
    (["calibrate", "coupled_clutches"], "has no calibration"),
]


@pytest.mark.parametrize("argv, message", MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_a_user_mistake_is_named_exits_2_and_writes_nothing(argv, message, tmp_path, capsys,
                                                           model_file):
    out = tmp_path / "out"
    argv = [a.replace("MODEL", model_file) for a in argv]
    if argv[0] in ("run", "optimise"):
        argv += ["--out", str(out)]
    rc, stdout, err = _run(argv, capsys)
    assert rc == 2, err
    assert err.startswith("error: ") and message in err and "Traceback" not in err
    assert not out.exists() and not os.listdir(tmp_path) == ["out"]


def test_an_output_folder_that_cannot_be_made_is_refused_before_running(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = _run(["run", "chariot", "--out", str(blocker / "sub")], capsys)
    assert rc == 2 and "Not a directory" in err


# ---- gearlib run: --t-end, --dt, --signals -------------------------------------------------
def test_run_options_select_signals_on_a_uniform_grid(tmp_path, capsys):
    """A 4-s upshift written every 10 ms: exactly the grid times, the chosen columns (globs and
    an expression) with units in the header, the expression equal to the product of its
    columns, and the values those of the run at the grid times."""
    out = tmp_path / "o"
    rc, stdout, err = _run(["run", "chariot", "--t-end", "4", "--dt", "0.01", "--signals",
                            "clutch_*.tau", "--signals", "clutch_low.w_rel", "--signals",
                            "heat_W=clutch_low.tau*clutch_low.w_rel", "--out", str(out)], capsys)
    assert rc == 0, err
    header, data = _csv(out / "upshift.csv")
    assert header == ["time_s", "clutch_low.tau [N.m]", "clutch_high.tau [N.m]",
                      "clutch_low.w_rel [rad/s]", "heat_W"]
    t = data[:, 0]
    np.testing.assert_allclose(t, 0.01 * np.arange(401), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(data[:, 4], data[:, 1] * data[:, 3])
    from gearlib.registry import get
    spec = get("chariot")
    res = spec.scenario("upshift").run(gearlib.Simulator(spec.build(), **spec.simulator_options),
                                       {}, t_end=4.0)
    for k, name in enumerate(["clutch_low.tau", "clutch_high.tau", "clutch_low.w_rel"]):
        expect = [res.at(name, ti) for ti in t]
        np.testing.assert_allclose(data[:, k + 1], expect, rtol=1e-9, atol=1e-9 * np.max(
            np.abs(expect)))
    notes = list(csv.DictReader(open(out / "upshift_columns.csv")))
    assert [r["column"] for r in notes] == ["time_s", "clutch_low.tau", "clutch_high.tau",
                                            "clutch_low.w_rel", "heat_W"]
    assert "opposes the slip" in notes[1]["description"]
    assert notes[4]["description"] == "= clutch_low.tau*clutch_low.w_rel"
    events = list(csv.DictReader(open(out / "upshift_events.csv")))
    assert [(e["component"], e["to_mode_name"]) for e in events] == [
        ("clutch_high", "forward"), ("clutch_low", "backward")]  # the lock comes at 5.45 s
    assert all(e["from_mode_name"] in ("free", "stuck") for e in events)


def test_a_model_file_runs_lists_its_parameters_and_gives_sensitivities(model_file, tmp_path,
                                                                       capsys):
    """The two-inertia lock-up from a file: the lock at W0 J1 J2 / (T (J1 + J2)); the heat of
    the slip 1/2 J1 J2 / (J1 + J2) W0^2 and its derivative by J1, W0^2 J2^2 / (2 (J1 + J2)^2)."""
    out = tmp_path / "o"
    rc, stdout, err = _run(["run", f"{model_file}:build", "--t-end", "3", "--out", str(out)],
                           capsys)
    assert rc == 0, err
    events = list(csv.DictReader(open(out / "run_events.csv")))
    assert len(events) == 1 and events[0]["to_mode_name"] == "stuck"
    assert float(events[0]["time_s"]) == pytest.approx(T_LOCK, abs=1e-7)
    rc, stdout, _ = _run(["params", f"{model_file}:build"], capsys)
    assert rc == 0 and "J1.J" in stdout and "c.mu_k" in stdout
    rc, stdout, err = _run(["sensitivity", f"{model_file}:build", "--t-end", "3", "--of",
                            "int:c.tau*c.w_rel@0:2", "--wrt", "J1.J,c.mu_k", "--json",
                            str(tmp_path / "d.json")], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "d.json").read_text())["of"]["int:c.tau*c.w_rel@0:2"]
    assert doc["value"] == pytest.approx(0.5 * J1 * J2 / (J1 + J2) * W0 ** 2, rel=1e-7)
    assert doc["d"]["J1.J"] == pytest.approx(W0 ** 2 * J2 ** 2 / (2 * (J1 + J2) ** 2), rel=1e-6)
    assert abs(doc["d"]["c.mu_k"]) < 1e-6  # the heat does not depend on the friction


# ---- the API: expressions, tape, to_pandas, resample ---------------------------------------
@pytest.fixture(scope="module")
def lockup():
    return gearlib.simulate(two_inertias(), 3.0, tape=True, rtol=1e-10, atol=1e-12)


def test_an_expression_of_signals_is_a_signal(lockup):
    res = lockup
    np.testing.assert_array_equal(res["c.tau*c.w_rel"], res["c.tau"] * res["c.w_rel"])
    np.testing.assert_allclose(res["abs(J1.w - J2.w) * 60 / (2*pi)"],
                               np.abs(res["J1.w"] - res["J2.w"]) * 60 / (2 * np.pi))
    assert "c.tau*c.w_rel" in res and "c.tau*nosuch" not in res and "c.tau*" not in res
    with pytest.raises(gearlib.GearlibError, match="unknown function 'sqr'; did you mean sqrt"):
        res["sqr(J1.w)"]
    with pytest.raises(gearlib.GearlibError, match="not allowed"):
        res["J1.w if J2.w else 0"]


def test_simulate_with_tape_gives_exact_derivatives_of_an_expression(lockup):
    """gearlib.simulate(..., tape=True) records the run; the Simulator is res.tape.sim. The
    heat up to 2 s is the relative kinetic energy lost in the lock-up (closed form), and J2.w
    at 0.5 s is T t / J2, so d/d mu_k = fn t / J2."""
    res = lockup
    r = sensitivity(res.tape.sim, res, ["int:c.tau*c.w_rel@0:2", "J2.w@0.5"], ["J1.J", "c.mu_k"])
    heat = r["int:c.tau*c.w_rel@0:2"]
    assert heat["value"] == pytest.approx(0.5 * J1 * J2 / (J1 + J2) * W0 ** 2, rel=1e-8)
    assert heat["d"]["J1.J"] == pytest.approx(W0 ** 2 * J2 ** 2 / (2 * (J1 + J2) ** 2), rel=1e-7)
    assert r["J2.w@0.5"]["d"]["c.mu_k"] == pytest.approx(10.0 * 0.5 / J2, rel=1e-8)


class _Spare(gearlib.Component):
    """A component whose parameter enters nothing."""
    k = gearlib.Parameter(2.0, "1", "a parameter no equation uses", positive=True)


def test_a_derivative_by_a_parameter_nothing_uses_warns():
    m = two_inertias()
    m.spare = _Spare()
    res = gearlib.simulate(m, 0.5, tape=True)
    unused = set(res.tape.sim.flat.unused_free_parameters())
    assert "spare.k" in unused and not {"J1.J", "J1.w0", "c.mu_k", "c.fn_max", "f.k"} & unused
    # what the clutch declares it does not use (refused by --set) is found unused, too
    assert {f"c.{n}" for n in m.c.unused_parameters()} <= unused
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sensitivity(res.tape.sim, res, ["J2.w@0.4"], ["c.mu_k"])
    assert not [w for w in caught if "no equation" in str(w.message)]
    with pytest.warns(UserWarning, match="spare.k: no equation, event or start value"):
        r = sensitivity(res.tape.sim, res, ["J2.w@0.4"], ["spare.k", "c.mu_k"])
    assert r["J2.w@0.4"]["d"]["spare.k"] == 0.0


def test_to_pandas_and_resample(lockup):
    pd = pytest.importorskip("pandas")
    res = lockup
    df = res.to_pandas(["J1.w", "c.mode", "c.tau*c.w_rel"])
    assert isinstance(df, pd.DataFrame) and df.index.name == "time_s"
    np.testing.assert_array_equal(df["J1.w"].to_numpy(), res["J1.w"])
    assert df.attrs["units"]["J1.w"] == "rad/s" and "stuck" in df.attrs["descriptions"]["c.mode"]
    g = res.resample(np.arange(0.0, 3.0 + 1e-9, 0.25))
    np.testing.assert_allclose(g["J2.w"], [res.at("J2.w", t) for t in g.time], rtol=1e-12)
    lock = g.time >= T_LOCK
    assert np.all(g["c.mode"][lock] == 0) and np.all(g["c.mode"][~lock] == -1)
    with pytest.raises(gearlib.GearlibError, match="within the run"):
        res.resample([0.0, 4.0])


def test_a_misspelt_port_names_the_ports_there_are():
    m = two_inertias()
    with pytest.raises(gearlib.ConnectorError, match="'flange_B'; did you mean flange_b"):
        _ = m.J1.flange_B
    assert not hasattr(m.J1, "flange_B") and getattr(m.J1, "nothing", 7) == 7


# ---- plots -----------------------------------------------------------------------------------
def test_a_signal_denser_than_the_pixels_is_drawn_as_its_envelope(lockup):
    import matplotlib.pyplot as plt
    from gearlib.plotting import ENVELOPE_BINS, envelope
    t = np.linspace(0.0, 1.0, 200_001)
    y = np.sin(2 * np.pi * 3000 * t) * (1 + t)  # 3 kHz: ~0.8 periods per bin of 1500
    tm, lo, hi, mean = envelope(t, y)
    assert len(tm) == ENVELOPE_BINS
    assert lo.min() == y.min() and hi.max() == y.max()
    # each bin's band holds every sample of that bin
    k = np.clip(np.searchsorted(np.linspace(0, 1, ENVELOPE_BINS + 1), t, side="right") - 1,
                0, ENVELOPE_BINS - 1)
    assert np.all(y >= lo[k]) and np.all(y <= hi[k])
    assert envelope(t[:3000], y[:3000]) is None  # at most two samples a bin: drawn as they are
    fig = lockup.plot(["J1.w", "c.mode"], title="lock-up")
    try:
        assert [a.get_ylabel() for a in fig.axes] == ["J1.w [rad/s]", "c.mode"]
        legend = fig.axes[0].get_legend()
        assert [x.get_text() for x in legend.get_texts()] == ["c -> stuck"]
        fig.canvas.draw()
        title = fig._suptitle.get_window_extent()
        top = fig.axes[0].get_tightbbox()
        assert title.y0 >= top.y1 - 1.0  # the title does not overlap the first panel
    finally:
        plt.close(fig)


# ---- listed names are accepted; not converged is exit code 3 ------------------------------
def test_every_listed_scenario_name_is_accepted(capsys):
    from gearlib.registry import systems
    assert main(["list"]) == 0
    listed = [ln.split()[1].rstrip(":") for ln in capsys.readouterr().out.splitlines()
              if ln.startswith("    --scenario ")]
    names = [n for spec in systems().values() for n in spec.scenarios]
    assert sorted(listed) == sorted(names)
    for spec in systems().values():
        for name in spec.scenarios:
            assert spec.scenario(name) is spec.scenarios[name]


def test_an_optimisation_with_an_impossible_deadline_exits_3_and_says_why(tmp_path, capsys):
    """A lock by 2 s, before the shift starts at 3 s, cannot be met: IPOPT stops at its one
    iteration, the profile is written and its JSON says why, with the objective's unit."""
    out = tmp_path / "opt"
    rc, stdout, err = _run(["optimise", "chariot", "--objective", "energy", "--deadline", "2",
                            "--knots", "2", "--max-iter", "1", "--out", str(out)], capsys)
    assert rc == 3, err
    doc = json.loads((out / "optimal_profile.json").read_text())
    assert doc["objective_unit"] == "J" and not doc["feasible"]
    lock = next(c for c in doc["constraints"] if "deadline" in c["name"])
    assert lock["after"] > 2.0 and "give a later --deadline" in doc["why"]
    assert "not converged or infeasible" in stdout and "objective energy [J]" in stdout


def test_calibrate_subcommand_writes_its_report_and_exit_code_follows_the_status(tmp_path,
                                                                                 capsys):
    path = tmp_path / "cal.json"
    rc, stdout, err = _run(["calibrate", "chariot", "--params", "h_eff", "--targets", "0",
                            "--max-iter", "1", "--json", str(path)], capsys)
    rep = json.loads(path.read_text())
    assert rc == (3 if rep["status"] == "maximum iterations" else 0), err
    assert set(rep["parameters"]) == {"h_eff"} and rep["why"]
    t = rep["targets"][0]
    assert t["metric"] == "output_moves_to_new_gear_s" and t["target"] == 3.8
    # the reported fit is no worse than the start (Levenberg-Marquardt accepts only descents)
    assert abs(t["calibrated"] - 3.8) <= abs(t["uncalibrated"] - 3.8) + 1e-12
    assert "| `h_eff` |" in stdout


def test_a_parameter_nothing_uses_is_refused_when_set_and_listed_so():
    """A DCMotor built without i0 has no start current in its equations: setting i0 for a run
    would change nothing, so it is refused, and the parameter table says why."""
    from gearlib.components.electrical import ConstantVoltage, DCMotor, Ground
    from gearlib.components.rotational import Inertia
    from gearlib.flatten import FlatSystem
    m = gearlib.Model("m")
    m.src = ConstantVoltage(V=10.0)
    m.g = Ground()
    m.mot = DCMotor(R=1.0, L=0.01, k_emf=0.1, J=0.01)
    m.load = Inertia(J=0.1, phi0=0.0, w0=0.0)
    m.connect(m.src.p, m.mot.p)
    m.connect(m.src.n, m.mot.n)
    m.connect(m.src.n, m.g.p)
    m.connect(m.mot.flange, m.load.flange_a)
    flat = FlatSystem(m)
    with pytest.raises(gearlib.ParameterError, match=r"mot\.i0 .* does not take effect: no "
                                                     r"equation, invariant"):
        gearlib.simulate(m, 0.1, params={"mot.i0": 2.0})
    assert "mot.i0" in flat.unused_free_parameters() and "mot.R" not in \
        flat.unused_free_parameters()
    res = gearlib.simulate(m, 0.1, params={"mot.R": 2.0})  # a used one takes effect
    assert res.final("load.w") < gearlib.simulate(m, 0.1).final("load.w")

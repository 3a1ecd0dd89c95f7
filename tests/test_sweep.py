"""Sweeps (gearlib.sweeps, gearlib sweep): designs, the table, Dask execution, failures,
resume, Sobol indices and gradients, checked against closed forms and one-by-one runs."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import gearlib
from gearlib.errors import GearlibError
from gearlib.sweeps import design

pytest.importorskip("distributed")
pytest.importorskip("SALib")

#: J1 (1 kg m2, 10 rad/s) -> a clutch slipping at T = 10 mu_k N m -> J2 (J2.J, at rest): it
#: locks at t_l = w0 J1 J2 / ((J1 + J2) T) at the common speed J1 w0 / (J1 + J2), the heat
#: of the lock is J1 J2 w0^2 / (2 (J1 + J2)) whatever T; a constant torque drives J3 from J3.w0
LOCKUP = textwrap.dedent("""
    from gearlib import Model
    from gearlib.components.blocks import Constant
    from gearlib.components.friction import Clutch
    from gearlib.components.rotational import ConstantTorque, Inertia


    def build():
        m = Model("lockup")
        m.J1 = Inertia(J=1.0, phi0=0.0, w0=10.0)
        m.c = Clutch(mu_k=0.5, cgeo=1.0, fn_max=10.0)
        m.J2 = Inertia(J=1.0, phi0=0.0, w0=0.0)
        m.f = Constant(k=1.0)
        m.connect(m.J1.flange_b, m.c.flange_a)
        m.connect(m.c.flange_b, m.J2.flange_a)
        m.connect(m.f.y, m.c.f_normalized)
        m.J3 = Inertia(J=1.0, phi0=0.0, w0=0.0)
        m.drive = ConstantTorque(tau_constant=1.0)
        m.connect(m.drive.flange, m.J3.flange_a)
        return m
""")
LOCK = "event:c@0:2=0"
HEAT = "int:c.tau*c.w_rel@0:2"


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "lockup.py"
    path.write_text(LOCKUP)
    return f"{path}:build"


def lock_time(mu, J2, J1=1.0, w0=10.0):
    return w0 * J1 * J2 / ((J1 + J2) * 10.0 * mu)


def _unit_of(name):
    return {"T_Lset": "N.m", "mu_k": "1", "J": "kg.m2"}[name]


# ---- designs ---------------------------------------------------------------------------------
def test_a_grid_is_full_factorial_in_the_declared_unit():
    a = design.parse_grid("T_Lset=100:400:4[lb.in]", _unit_of)
    b = design.parse_grid("mu_k=0.1:0.3:3", _unit_of)
    lbin = 0.0254 * 4.4482216152605
    assert a.values() == pytest.approx(np.array([100, 200, 300, 400]) * lbin, rel=1e-15)
    pts = design.points([a, b], [])
    assert len(pts) == 12
    assert {(p["T_Lset"], p["mu_k"]) for p in pts} == {(x, y) for x in a.values()
                                                       for y in b.values()}
    assert [p["mu_k"] for p in pts[:3]] == pytest.approx([0.1, 0.2, 0.3])  # the last axis fastest


@pytest.mark.parametrize("text, mean, std", [
    ("J=uniform(2,4)", 3.0, 2 / math.sqrt(12)),
    ("J=normal(3,0.5)", 3.0, 0.5),
    ("J=lognormal(2,0.25)", 2 * math.exp(0.25 ** 2 / 2),
     2 * math.sqrt((math.exp(0.25 ** 2) - 1) * math.exp(0.25 ** 2))),
    ("J=truncnormal(3,1,2.5,5)", None, None)])
@pytest.mark.parametrize("kind", ["mc", "lhs"])
def test_samples_follow_their_distribution(text, mean, std, kind):
    """Means and standard deviations of 4000 points within 4 standard errors of the exact
    ones; the truncated normal stays inside its bounds and matches SciPy's moments."""
    from scipy import stats
    d = design.parse_sample(text, _unit_of)
    x = np.array([p["J"] for p in design.points([], [d], 4000, kind, seed=3)])
    if mean is None:
        lo, hi = (2.5 - 3) / 1, (5 - 3) / 1
        mean, std = stats.truncnorm.mean(lo, hi, 3, 1), stats.truncnorm.std(lo, hi, 3, 1)
        assert x.min() >= 2.5 and x.max() <= 5.0
    assert abs(x.mean() - mean) < 4 * std / math.sqrt(len(x))
    assert abs(x.std() - std) < 4 * std * math.sqrt(2.0 / len(x)) + 1e-3 * std
    assert d.std() == pytest.approx(std, rel=1e-12)


def test_a_latin_hypercube_puts_one_point_in_every_stratum():
    dists = [design.parse_sample("J=normal(3,0.5)", _unit_of),
             design.parse_sample("mu_k=uniform(0.1,0.2)", _unit_of)]
    pts = design.points([], dists, 50, "lhs", seed=1)
    from scipy import stats
    strata_J = np.floor(stats.norm.cdf([p["J"] for p in pts], 3, 0.5) * 50).astype(int)
    strata_mu = np.floor((np.array([p["mu_k"] for p in pts]) - 0.1) / 0.1 * 50).astype(int)
    assert sorted(strata_J) == list(range(50)) and sorted(strata_mu) == list(range(50))


def test_a_sobol_design_has_n_times_d_plus_2_points():
    dists = [design.parse_sample(f"{n}=uniform(1,2)", _unit_of) for n in ("J", "mu_k")]
    assert len(design.points([], dists, 64, "sobol")) == 64 * 4
    with pytest.raises(GearlibError, match="power of 2"):
        design.points([], dists, 60, "sobol")


@pytest.mark.parametrize("text, match", [
    ("J=1:2", "expected NAME=START:STOP:N"), ("J=1:2:x", "whole number"),
    ("J=1:2:1", "N >= 2"), ("J=1:2:3[s]", "cannot convert 's'"), ("J=1:inf:3", "finite")])
def test_a_bad_grid_says_what_to_write(text, match):
    with pytest.raises(GearlibError, match=match):
        design.parse_grid(text, _unit_of)


@pytest.mark.parametrize("text, match", [
    ("J=gauss(1,2)", "no distribution 'gauss'"), ("J=normal(1)", "takes 2 arguments"),
    ("J=uniform(2,1)", "low must be below high"), ("J=normal(1,-1)", "std must be > 0"),
    ("J=lognormal(-1,0.1)", "median and sigma must be > 0"),
    ("J=truncnormal(0,1,8,9)", "almost no probability")])
def test_a_bad_distribution_says_what_to_write(text, match):
    with pytest.raises(GearlibError, match=match):
        design.parse_sample(text, _unit_of)


# ---- runs and the table ----------------------------------------------------------------------
def _metrics(df):
    return df.drop(columns=["wall_s", "worker"])


def test_a_sweep_on_a_two_worker_cluster_equals_the_runs_made_one_by_one(model_file):
    """The same table (bit for bit, but wall time and worker) on a 2-worker LocalCluster as in
    this process, and each row as a plain simulation of its own; the lock times and their
    gradients agree with the closed form."""
    kw = dict(t_end=2.0, grid=["c.mu_k=0.4:0.8:3", "J2.J=0.5:1.5:3"],
              metrics=[LOCK, "J2.w@2", HEAT], gradients=True, progress=False)
    here = gearlib.sweep(model_file, workers=0, **kw)
    dask = gearlib.sweep(model_file, workers=2, **kw)
    assert _metrics(here).equals(_metrics(dask))
    assert len(set(dask["worker"])) == 2
    plain = gearlib.sweep(model_file, workers=2, **{**kw, "gradients": False})
    from gearlib.cli.common import system
    build = system(model_file).build
    for _, row in plain.iterrows():  # the values on the samples, as a plain run gives them
        res = gearlib.simulate(build(), t_end=2.0, params={"c.mu_k": row["c.mu_k"],
                                                            "J2.J": row["J2.J"]})
        assert row["J2.w@2"] == res.at("J2.w", 2.0)
        assert row[LOCK] == res.events[0].time
    for _, row in here.iterrows():
        mu, J2 = row["c.mu_k"], row["J2.J"]
        t_l = lock_time(mu, J2)
        assert row[LOCK] == pytest.approx(t_l, abs=1e-7)
        assert row[f"d({LOCK})/d(c.mu_k)"] == pytest.approx(-t_l / mu, rel=1e-6)
        assert row[f"d({LOCK})/d(J2.J)"] == pytest.approx(t_l / J2 / (1 + J2), rel=1e-6)
        assert row[HEAT] == pytest.approx(0.5 * J2 / (1 + J2) * 100.0, rel=1e-6)
        assert row[f"d({HEAT})/d(c.mu_k)"] == pytest.approx(0.0, abs=1e-6)


def test_a_failing_design_point_is_a_row_with_its_error(model_file):
    df = gearlib.sweep(model_file, t_end=2.0, grid=["J2.J=-0.5:1.5:3"], metrics=[LOCK],
                       workers=0, progress=False)
    assert list(df["status"]) == ["failed", "ok", "ok"]
    assert "J2.J" in df["error"][0] and "ParameterError" in df["error"][0]
    assert math.isnan(df[LOCK][0])
    assert df[LOCK][1:].to_numpy() == pytest.approx([lock_time(0.5, 0.5), lock_time(0.5, 1.5)],
                                                    abs=1e-7)


def test_a_metric_that_does_not_occur_is_nan_and_the_others_are_kept(model_file):
    """With mu_k = 0.3 and J2 = 2 the clutch locks at 2.22 s, after the run's end."""
    df = gearlib.sweep(model_file, t_end=2.0, grid=["c.mu_k=0.3:0.5:2", "J2.J=2:2:1"],
                       metrics=[LOCK, "J2.w@2"], gradients=True, workers=0, progress=False)
    assert list(df["status"]) == ["ok", "ok"]
    assert math.isnan(df[LOCK][0]) and math.isnan(df[f"d({LOCK})/d(c.mu_k)"][0])
    assert df["J2.w@2"][0] == pytest.approx(3.0 * 2.0 / 2.0, rel=1e-6)  # T t / J2, slipping
    assert df["d(J2.w@2)/d(c.mu_k)"][0] == pytest.approx(10.0 * 2.0 / 2.0, rel=1e-6)
    assert df[LOCK][1] == pytest.approx(lock_time(0.5, 2.0), abs=1e-7)


def test_a_worker_killed_in_mid_sweep_leaves_no_row_out(model_file):
    """One of two workers is killed (SIGKILL) after the first rows arrive; Dask reschedules
    its tasks on the other and on the worker the nanny restarts."""
    from distributed import Client, LocalCluster
    import logging
    grid = ["c.mu_k=0.4:0.8:6", "J2.J=0.5:1.5:4"]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as c:
        pids = sorted(c.run(os.getpid).values())
        killed = []

        def kill_one(progress):
            if progress.done >= 3 and not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
        df = gearlib.sweep(model_file, t_end=2.0, grid=grid, metrics=[LOCK], batch=1,
                           scheduler=c, progress=kill_one)
    assert killed and len(df) == 24 and set(df["status"]) == {"ok"}
    assert sorted(df["run"]) == list(range(24))
    expect = [lock_time(r["c.mu_k"], r["J2.J"]) for _, r in df.iterrows()]
    assert df[LOCK].to_numpy() == pytest.approx(expect, abs=1e-7)


def test_resume_makes_only_the_missing_runs(model_file, tmp_path):
    kw = dict(t_end=2.0, grid=["c.mu_k=0.4:0.8:4", "J2.J=0.5:1.5:3"], metrics=[LOCK],
              workers=0, batch=1, out=str(tmp_path / "sw"))

    def stop_after_5(progress):
        if progress.done == 5:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        gearlib.sweep(model_file, progress=stop_after_5, **kw)
    kept = gearlib.sweeps.store.Store(kw["out"]).table()
    assert list(kept["run"]) == [0, 1, 2, 3, 4]
    made = []
    df = gearlib.sweep(model_file, resume=True, progress=lambda p: made.append(p.done), **kw)
    assert made == list(range(6, 13))  # 7 runs made, counted on from the 5 kept
    whole = gearlib.sweep(model_file, progress=False, **{**kw, "out": None})
    assert _metrics(df).equals(_metrics(whole))
    import pandas as pd
    csv = pd.read_csv(tmp_path / "sw" / "sweep.csv")
    assert np.array_equal(csv[LOCK].to_numpy(), df[LOCK].to_numpy())  # the CSV round-trips
    assert list(csv["run"]) == list(range(12))


def test_sobol_indices_of_an_additive_output_match_the_closed_form(model_file, tmp_path):
    """J3.w at 1 s is J3.w0 + tau_constant (J3 = 1 kg m2): with J3.w0 ~ U(0, 10) and tau ~
    U(0, 4) the indices are S = 100/116 and 16/116 (first order = total); the gradients are 1,
    so nu = 1 and the DGSM bounds (b - a)^2 nu / (pi^2 Var) hold above the total indices."""
    import pandas as pd
    out = tmp_path / "sobol"
    df = gearlib.sweep(model_file, t_end=1.0, sample=["J3.w0=uniform(0,10)",
                                                      "drive.tau_constant=uniform(0,4)"],
                       samples=512, design="sobol", seed=7, metrics=["J3.w@1"],
                       gradients=True, workers=0, out=str(out), progress=False)
    assert len(df) == 512 * 4
    assert df["J3.w@1"].to_numpy() == pytest.approx(df["J3.w0"] + df["drive.tau_constant"],
                                                    abs=1e-9)
    sob = pd.read_csv(out / "sobol.csv").set_index("input")
    exact = {"J3.w0": 100 / 116, "drive.tau_constant": 16 / 116}
    for name, s in exact.items():
        assert abs(sob.loc[name, "S1"] - s) < max(sob.loc[name, "S1_conf"], 0.02)
        assert abs(sob.loc[name, "ST"] - s) < max(sob.loc[name, "ST_conf"], 0.02)
    dg = pd.read_csv(out / "dgsm.csv").set_index("input")
    assert dg["nu"].to_numpy() == pytest.approx([1.0, 1.0], abs=1e-9)
    var = np.var(df["J3.w@1"])
    assert dg.loc["J3.w0", "ST_bound"] == pytest.approx(100 / math.pi ** 2 / var, rel=1e-9)
    for name, s in exact.items():
        assert dg.loc[name, "ST_bound"] >= s
    for png in ("scatter.png", "histograms.png", "sobol.png"):
        assert (out / png).stat().st_size > 5_000  # drawn, not empty


# ---- the command line ------------------------------------------------------------------------
def _cli(*args):
    from gearlib.cli import main
    return main(list(args))


@pytest.mark.parametrize("args, message", [
    (["--grid", "J2.J=0.5:1.5"], "expected NAME=START:STOP:N"),
    (["--grid", "J2.JJ=0.5:1.5:3"], "did you mean J2.J"),
    (["--sample", "J2.J=gamma(1,2)", "--samples", "4"], "no distribution 'gamma'"),
    (["--sample", "J2.J=uniform(1,2)"], "--samples N"),
    (["--sample", "J2.J=uniform(1,2)", "--samples", "6", "--design", "sobol"], "power of 2"),
    (["--grid", "J2.J=1:2:3", "--metric", "J9.w@1"], "no signal 'J9.w'"),
    (["--grid", "J2.J=1:2:3", "--metric", "peak"], "not a named metric"),
    (["--grid", "J2.J=1:2:3", "--set", "J2.J=2"], "both set (--set) and swept"),
    ([], "a sweep needs inputs"),
    (["--grid", "J2.J=1:2:3", "--workers", "-1"], "--workers -1"),
])
def test_a_bad_sweep_exits_2_names_the_mistake_and_writes_nothing(model_file, tmp_path, capsys,
                                                                   args, message):
    out = tmp_path / "sw"
    assert _cli("sweep", model_file, "--t-end", "2", "--metric", "J2.w@2", *args,
                "--out", str(out)) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("t_end, message", [([], "give --t-end S"), (["--t-end", "-1"], "> 0")])
def test_a_model_file_sweep_needs_the_end_of_its_runs(model_file, tmp_path, capsys, t_end,
                                                      message):
    out = tmp_path / "sw"
    assert _cli("sweep", model_file, *t_end, "--grid", "J2.J=1:2:2", "--metric", "J2.w@1",
                "--workers", "0", "--out", str(out)) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_the_command_line_refuses_another_sweep_in_the_same_folder(model_file, tmp_path, capsys):
    out = str(tmp_path / "sw")
    base = ["sweep", model_file, "--t-end", "2", "--metric", LOCK, "--workers", "0", "--out", out]
    assert _cli(*base, "--grid", "J2.J=0.5:1.5:3") == 0
    assert "3 runs, 0 failed" in capsys.readouterr().out
    assert _cli(*base, "--grid", "J2.J=0.5:1.5:3") == 2
    assert "--resume to continue it" in capsys.readouterr().err
    assert _cli(*base, "--grid", "J2.J=0.5:1.5:4", "--resume") == 2
    assert "differs in grid" in capsys.readouterr().err
    assert _cli(*base, "--grid", "J2.J=0.5:1.5:3", "--resume") == 0


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_command_line_sweep_resumes(model_file, tmp_path, stop):
    """Ctrl-C (SIGINT) or kill (SIGTERM) stops the sweep with exit code 130, its rows kept;
    the same command with --resume makes only the runs that have no row."""
    import pandas as pd
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "gearlib.cli", "sweep", model_file, "--t-end", "2",
           "--grid", "c.mu_k=0.4:0.8:20", "--grid", "J2.J=0.5:1.5:20", "--metric", LOCK,
           "--workers", "0", "--batch", "1", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (out / "parts").exists() and time.time() < deadline and p.poll() is None:
        time.sleep(0.05)
    time.sleep(1.5)
    p.send_signal(stop)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    assert "--resume continues" in stdout
    first = pd.read_parquet(out / "sweep.parquet")
    assert 0 < len(first) < 400
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    df = pd.read_parquet(out / "sweep.parquet")
    assert list(df["run"]) == list(range(400)) and set(df["status"]) == {"ok"}
    second = set(df["worker"]) - set(first["worker"])
    assert (df["worker"].isin(second)).sum() == 400 - len(first)
    expect = [lock_time(r["c.mu_k"], r["J2.J"]) for _, r in df.iterrows()]
    assert df[LOCK].to_numpy() == pytest.approx(expect, abs=1e-7)


def test_the_chariot_sweep_gradient_matches_differences(tmp_path):
    """d(clutch heat)/d(T_Lset) of the upshift from a 3-point sweep: the exact gradient at the
    middle against the central difference of the outer two (h = 0.2 % of the load)."""
    from gearlib.systems.chariot.parameters import chariot_parameters
    T = chariot_parameters()["T_Lset"]
    h = 2e-3 * T
    df = gearlib.sweep("chariot", grid=[f"T_Lset={T - h!r}:{T + h!r}:3"],
                       metrics=["clutch_heat_J", "output_settles_s"], gradients=True,
                       workers=2, progress=False)
    assert set(df["status"]) == {"ok"}
    heat = df["clutch_heat_J"].to_numpy()
    fd = (heat[2] - heat[0]) / (2 * h)
    assert df["d(clutch_heat_J)/d(T_Lset)"][1] == pytest.approx(fd, rel=2e-3)
    assert "d(output_settles_s)/d(T_Lset)" not in df  # a sample-based metric: no gradient
    assert 4.0 < df["output_settles_s"][1] < 8.0


def test_a_sweep_runs_on_an_existing_cluster_by_its_address(model_file):
    """--scheduler ADDRESS: the cluster (here a LocalCluster started by the test) does the runs;
    its workers' processes are not this one."""
    import logging
    from distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster:
        df = gearlib.sweep(model_file, t_end=2.0, grid=["c.mu_k=0.4:0.8:3"], metrics=[LOCK],
                           scheduler=cluster.scheduler_address, progress=False)
    assert df[LOCK].to_numpy() == pytest.approx([lock_time(m, 1.0) for m in (0.4, 0.6, 0.8)],
                                                abs=1e-7)
    assert not any(w.endswith(f":{os.getpid()}") for w in df["worker"])


def test_an_unreachable_scheduler_is_bad_input(model_file, tmp_path, capsys):
    out = tmp_path / "sw"
    assert _cli("sweep", model_file, "--t-end", "2", "--grid", "J2.J=1:2:2", "--metric", LOCK,
                "--scheduler", "tcp://127.0.0.1:9", "--out", str(out)) == 2
    assert "cannot reach a Dask scheduler there" in capsys.readouterr().err
    assert not out.exists()


def test_a_run_that_kills_its_worker_every_time_is_a_failed_row(model_file):
    """A task whose run 2 ends its worker process each time: after Dask's allowed failures its
    batch is split into single runs; run 2 is a failed row (KilledWorker), its neighbours in
    the batch and the other batches are complete."""
    import logging
    from distributed import Client, LocalCluster
    from gearlib.sweeps.api import _prepare
    from gearlib.sweeps.execute import run_dask
    from gearlib.sweeps.study import run_batch

    def crashing(study, batch):
        if any(run == 2 for run, _ in batch):
            os._exit(3)
        return run_batch(study, batch)
    prep = _prepare(model_file, None, ["c.mu_k=0.4:0.8:6"], [], None, "mc", 0, [LOCK], False,
                    (), 2.0, None)
    todo = list(enumerate(prep.points))
    rows = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as c:
        run_dask(c, prep.study, [todo[:3], todo[3:]], rows.extend, task=crashing)
    rows.sort(key=lambda r: r["run"])
    assert [r["run"] for r in rows] == list(range(6))
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "ok", "ok", "ok"]
    assert rows[2]["error"].startswith("KilledWorker") and math.isnan(rows[2][LOCK])
    assert rows[0][LOCK] == pytest.approx(lock_time(0.4, 1.0), abs=1e-7)


def test_the_named_metrics_are_listed_with_their_units(capsys):
    assert _cli("sweep", "chariot", "--list-metrics") == 0
    out = capsys.readouterr().out
    assert "clutch_heat_J" in out and "[J]" in out and "(has gradients)" in out
    assert "output_settles_s" in out

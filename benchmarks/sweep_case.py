"""Sweep throughput (``gearlib.sweep``): the same Chariot upshift sweep on a LocalCluster of 1
and of 2 worker processes, and the per-run overhead against plain warm runs in one process.

Throughput counts the runs from the first row to the last, on workers that have built the
model (the cluster's start and a warm-up sweep of one run per worker are reported apart, as
``startup_s``); ``wall_s`` is the whole timed sweep, with its pilot run in this process. The
plain baseline runs the same design points one after another with one Simulator, warm, here.
"""
from __future__ import annotations

import time


def _timed_sweep(n_runs, workers, t_end, log):
    """The sweep on a LocalCluster of ``workers`` whose workers have built the model (a warm-up
    sweep of one run per worker first): (table, wall, runs/s between the first and the last
    row, cluster start and warm-up [s])."""
    import logging

    import gearlib
    from distributed import Client, LocalCluster
    from gearlib.systems.chariot.parameters import chariot_parameters
    T = chariot_parameters()["T_Lset"]
    kw = dict(metrics=["clutch_heat_J", "output_settles_s"], t_end=t_end, batch=1, progress=False)
    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as c:
        gearlib.sweep("chariot", grid=[f"T_Lset={T!r}:{T!r}:{workers}"], scheduler=c, **kw)
        startup = time.perf_counter() - t0
        stamps = []
        t1 = time.perf_counter()
        df = gearlib.sweep("chariot", grid=[f"T_Lset={0.8 * T!r}:{T!r}:{n_runs}"], scheduler=c,
                           **{**kw, "progress": lambda p: stamps.append(time.perf_counter())})
        total = time.perf_counter() - t1
    log(f"[sweep] {workers} worker(s): {n_runs} runs in {total:.1f} s")
    first, last = stamps[0], stamps[-1]
    rate = (len(stamps) - 1) / (last - first) if last > first else None
    return df, total, rate, startup


def _plain(df, t_end):
    """Warm plain runs of the same points in this process: seconds per run."""
    from gearlib.simulate import Simulator
    from gearlib.systems.chariot import SIM_OPTIONS, model, scenarios
    sim = Simulator(model.build(), **SIM_OPTIONS)
    scenarios.run("upshift", sim, {"T_Lset": float(df["T_Lset"][0])}, t_end=t_end)  # warm-up
    t0 = time.perf_counter()
    for v in df["T_Lset"]:
        scenarios.run("upshift", sim, {"T_Lset": float(v)}, t_end=t_end)
    return (time.perf_counter() - t0) / len(df)


def sweep_case(rec, n_runs=16, t_end=None, log=print):
    """Records of the ``sweep`` case (module docstring)."""
    case = "sweep_chariot_upshift"
    one, total1, rate1, start1 = _timed_sweep(n_runs, 1, t_end, log)
    two, total2, rate2, start2 = _timed_sweep(n_runs, 2, t_end, log)
    cols = ["clutch_heat_J", "output_settles_s"]
    same = one[cols].equals(two[cols])
    plain = _plain(one, t_end)
    rec.add(case, "runs", n_runs, "1", note="grid of T_Lset from 0.8x to 1x the paper's load")
    rec.add(case, "throughput_1_worker", rate1, "runs/s")
    rec.add(case, "throughput_2_workers", rate2, "runs/s")
    if rate1 and rate2:
        rec.add(case, "speedup_2_vs_1", rate2 / rate1, "1", target=">= 1.8",
                met=rate2 / rate1 >= 1.8)
    rec.add(case, "startup_s_1_worker", start1, "s",
            note="cluster start and a warm-up sweep of one run per worker (each builds the model)")
    rec.add(case, "startup_s_2_workers", start2, "s")
    rec.add(case, "wall_s_1_worker", total1, "s", note="the timed sweep, with its pilot run")
    rec.add(case, "wall_s_2_workers", total2, "s")
    rec.add(case, "plain_warm_run_s", plain, "s", note="the same points, one Simulator, here")
    if rate1:
        rec.add(case, "overhead_per_run_1_worker", 1.0 / rate1 / plain - 1.0, "1",
                note="(seconds per run on 1 worker) / (a plain warm run) - 1")
    rec.add(case, "tables_equal_1_and_2_workers", bool(same), "bool")
    for n, df, rate in ((1, one, rate1), (2, two, rate2)):
        if rate:  # the workers' time outside the runs: Dask, pickling, the rows' transfer
            busy = float(df["wall_s"].iloc[1:].mean()) * rate / n
            rec.add(case, f"scheduling_overhead_{n}_worker{'s' if n > 1 else ''}", 1.0 - busy,
                    "1", target="<= 0.05", met=1.0 - busy <= 0.05,
                    note="1 - (mean run time on a worker) x throughput / workers")
    return rec

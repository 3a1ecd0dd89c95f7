"""Sweep throughput (``gearlib.sweep``): the same Chariot upshift sweep on a LocalCluster of 1
and of 2 worker processes, and the per-run overhead against plain warm runs in one process.

Both clusters are started and warmed up (a sweep of one run per worker: each builds the model)
first, their start-up reported apart as ``startup_s``; then the timed sweeps alternate between
them, ``reps`` each, and the plain baseline runs the same design points one after another with
one warm Simulator in this process between them. Throughput counts the runs from the moment
they are sent out (after the sweep's pilot run) to the last row; medians with their spreads.
"""
from __future__ import annotations

import contextlib
import logging
import time

METRICS = ["clutch_heat_J", "output_settles_s"]


def _grid(n, lo=0.8, hi=1.0):
    from gearlib.systems.chariot.parameters import chariot_parameters
    T = chariot_parameters()["T_Lset"]
    return [f"T_Lset={lo * T!r}:{hi * T!r}:{n}"]


def _timed(c, n_runs, t_end):
    """One timed sweep on the client ``c``: (table, runs/s, wall [s])."""
    import gearlib
    stamps = []
    t0 = time.perf_counter()
    df = gearlib.sweep("chariot", grid=_grid(n_runs), metrics=METRICS, t_end=t_end, batch=1,
                       scheduler=c, progress=lambda p: stamps.append((p.t0, time.perf_counter())))
    started, last = stamps[0][0], stamps[-1][1]  # (the progress line starts with the runs)
    return df, n_runs / (last - started), time.perf_counter() - t0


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


def _measure(n_runs, reps, t_end, log):
    import gearlib
    from distributed import Client, LocalCluster
    out = {1: {"rate": [], "wall": [], "overhead": []}, 2: {"rate": [], "wall": [], "overhead": []}}
    plain = []
    with contextlib.ExitStack() as stack:
        clients = {}
        for n in (1, 2):
            t0 = time.perf_counter()
            cluster = stack.enter_context(LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                silence_logs=logging.ERROR))
            clients[n] = stack.enter_context(Client(cluster))
            gearlib.sweep("chariot", grid=_grid(n, 1.0), metrics=METRICS, t_end=t_end,
                          scheduler=clients[n], progress=False)
            out[n]["startup"] = time.perf_counter() - t0
        for r in range(reps):
            for n in (1, 2):
                df, rate, wall = _timed(clients[n], n_runs, t_end)
                out[n]["rate"].append(rate)
                out[n]["wall"].append(wall)
                # the workers' time outside the runs: Dask, pickling, the rows' transfer
                out[n]["overhead"].append(1.0 - float(df["wall_s"].mean()) * rate / n)
                out[n]["table"] = df
                log(f"[sweep] rep {r + 1}: {n} worker(s), {n_runs} runs, {rate:.3g} runs/s")
            plain.append(_plain(df, t_end))
    return out, plain


def sweep_case(rec, n_runs=24, reps=3, t_end=None, log=print):
    """Records of the ``sweep`` case (module docstring)."""
    import statistics
    case = "sweep_chariot_upshift"
    out, plain = _measure(n_runs, reps, t_end, log)
    one, two = out[1], out[2]
    cols = ["run", "T_Lset"] + METRICS
    rec.add(case, "runs", n_runs, "1", note="grid of T_Lset from 0.8x to 1x the paper's load")
    rec.add(case, "throughput_1_worker", None, "runs/s", samples=one["rate"])
    rec.add(case, "throughput_2_workers", None, "runs/s", samples=two["rate"])
    speedups = [b / a for a, b in zip(one["rate"], two["rate"], strict=True)]
    s = statistics.median(speedups)
    rec.add(case, "speedup_2_vs_1", None, "1", samples=speedups, target=">= 1.8", met=s >= 1.8,
            note="per repetition, the two sweeps made one after the other")
    for n, o in ((1, one), (2, two)):
        tag = f"{n}_worker{'s' if n > 1 else ''}"
        rec.add(case, f"startup_s_{tag}", o["startup"], "s",
                note="cluster start and a warm-up sweep of one run per worker (each builds the "
                     "model)")
        rec.add(case, f"wall_s_{tag}", None, "s", samples=o["wall"],
                note="the timed sweep, with its pilot run in this process")
        ov = statistics.median(o["overhead"])
        rec.add(case, f"scheduling_overhead_{tag}", None, "1", samples=o["overhead"],
                target="<= 0.05", met=ov <= 0.05,
                note="1 - (mean run time on a worker) x throughput / workers")
    p = statistics.median(plain)
    rec.add(case, "plain_warm_run_s", None, "s", samples=plain,
            note="the same points, one Simulator, in this process")
    per_run = [1.0 / r / q - 1.0 for r, q in zip(one["rate"], plain, strict=True)]
    rec.add(case, "overhead_per_run_1_worker", None, "1", samples=per_run,
            note="(seconds per run on 1 worker) / (a plain warm run, same repetition) - 1")
    rec.add(case, "real_time_factor_2_workers", None, "1",
            samples=[r * (t_end or 8.0) for r in two["rate"]],
            note="simulated seconds per wall second, both workers together")
    rec.add(case, "tables_equal_1_and_2_workers", bool(one["table"][cols].equals(two["table"][cols])),
            "bool")
    log(f"[sweep] plain warm run {p:.3f} s")
    return rec

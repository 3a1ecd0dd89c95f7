"""``gearlib run``: simulate a scenario (or a model file) and write its files.

Files in ``--out DIR``, named after the scenario: ``NAME.csv`` (``time_s`` and the signals,
each header ``name [unit]``), ``NAME_columns.csv`` (each column's unit and description with its
sign convention), ``NAME_events.csv`` (mode switches with their codes and names) and
``NAME.png``. A failed run writes what it computed and ``NAME_FAILED.txt``.
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import GearlibError, SimulationError
from .common import (add_command, add_sets, add_simulation, add_system, check_output_folder,
                     check_t_end, simulator_options, system)

EXAMPLES = [
    "gearlib run chariot --out out                      # the upshift (default scenario)",
    "gearlib run chariot --scenario downshift --set J_L=96.06[ozf.in.s2] --out out",
    "gearlib run chariot --t-end 5 --dt 0.01 --signals 'clutch_*.tau' --out out",
    "gearlib run chariot --signals 'heat_W=clutch_low.tau*clutch_low.w_rel' --out out",
    "gearlib run my_model.py:build --t-end 2 --rtol 1e-8 --out out",
]


def add_parser(sub):
    p = add_command(sub, "run", "simulate a scenario; write CSV, column notes, events and a PNG",
                    __doc__.split("\n\n", 1)[1], EXAMPLES)
    add_system(p)
    add_sets(p)
    add_simulation(p)
    p.add_argument("--dt", type=float, default=None, metavar="S",
                   help="write the CSV on a uniform time grid of this step [s] (without the "
                        "samples before and after each event; default: every sample)")
    p.add_argument("--signals", action="append", default=[], metavar="PATTERN|NAME=EXPR",
                   help="the CSV's columns: glob patterns of signal names ('clutch_*.tau'; * "
                        "matches within a name part, ** across dots: '**.mode'), or NAME=EXPR "
                        "for a derived column from an expression of signals (+ - * / **, abs, "
                        "sqrt, min, max, ...); repeatable; default: the scenario's columns")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the files")
    p.add_argument("--profile", default=None, metavar="JSON",
                   help="clutch schedule from 'gearlib optimise' (its optimal_profile.json)")
    p.set_defaults(func=cmd_run)


def cmd_run(args):
    spec = system(args.system)
    scenario = spec.scenario(args.scenario)
    t_end = check_t_end(args, spec)
    check_output_folder(args.out)
    if args.dt is not None and not (args.dt > 0):
        raise GearlibError(f"--dt {args.dt:g}: give the output step in seconds, > 0")
    if args.profile is not None and not os.path.isfile(args.profile):
        raise GearlibError(f"--profile {args.profile}: no such file (gearlib optimise writes "
                           f"optimal_profile.json)")
    extra = {"profile": args.profile} if args.profile else {}
    if t_end is not None:
        extra["t_end"] = t_end
    res, paths = run_system(spec, scenario, args.set, args.out, simulator_options(spec, args),
                            extra, signals=args.signals, dt=args.dt)
    print(f"{spec.name} / {scenario.name}: {len(res.time)} samples to t = {res.t_end:g} s, "
          f"{len(res.events)} mode switches")
    for k in ("csv", "columns", "events", "png"):
        print(f"wrote {paths[k]}")
    return 0


def run_system(spec, scenario, sets, out, sim_options=None, extra=None, signals=(), dt=None):
    """Build, simulate and write the files (module docstring); returns (results, paths)."""
    from ..settings import parse_sets
    from ..simulate import Simulator
    sim = Simulator(spec.build(), **(sim_options or spec.simulator_options))
    params = parse_sets(sets, sim.flat)
    sim.flat.parameter_values(params)  # validates names and values before running
    if dt is not None and (extra or {}).get("t_end") and dt > extra["t_end"]:
        raise GearlibError(f"--dt {dt:g} is longer than the run ({extra['t_end']:g} s)")
    try:
        res = scenario.run(sim, params, **(extra or {}))
    except SimulationError as exc:
        exc.paths = {}
        if exc.result is not None and len(exc.result.time):
            exc.paths = write_files(exc.result, spec, scenario, out, signals, dt, partial=True)
            note = os.path.join(out, f"{scenario.name}_FAILED.txt")
            with open(note, "w") as fh:
                fh.write(failure_note(exc, exc.paths))
            exc.paths["note"] = note
        raise
    return res, write_files(res, spec, scenario, out, signals, dt)


def output_columns(res, scenario, signals):
    """The CSV's column names: from ``--signals`` (patterns and NAME=EXPR, attached to ``res``)
    or the scenario's; every name checked before anything is written."""
    if not signals:
        return list(scenario.columns(res)) if scenario.columns else res.signals()
    cols = []
    for item in signals:
        name, eq, expr = item.partition("=")
        if eq:
            name = name.strip()
            if not name or name in res:
                raise GearlibError(f"--signals {item!r}: give the derived column a new name, "
                                   f"NAME=EXPR (e.g. heat_W=clutch.tau*clutch.w_rel)")
            res.add_signal(name, res[expr.strip()], "", f"= {expr.strip()}")
            cols.append(name)
        else:
            cols += [c for c in res.select([item.strip()]) if c not in cols]
    return cols


def write_files(res, spec, scenario, out, signals=(), dt=None, partial=False):
    """CSV (units in the header), column notes, events CSV and PNG; returns their paths."""
    cols = output_columns(res, scenario, signals)
    table = res
    if dt is not None:
        n = int(np.floor((res.t_end - res.time[0]) / dt * (1 + 1e-12))) + 1
        table = res.resample(res.time[0] + dt * np.arange(n))
    os.makedirs(out, exist_ok=True)
    name = scenario.name
    paths = {"csv": table.to_csv(os.path.join(out, f"{name}.csv"), cols, header_units=True),
             "columns": res.columns_to_csv(os.path.join(out, f"{name}_columns.csv"), cols),
             "events": res.events_to_csv(os.path.join(out, f"{name}_events.csv"))}
    png = os.path.join(out, f"{name}.png")
    if scenario.figure:
        scenario.figure(res, png)
    else:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        title = f"{spec.name}: {name}" + (" (failed: results up to the failure)" if partial else "")
        fig = res.plot(*cols[:6], title=title)
        fig.savefig(png, dpi=120)
        plt.close(fig)
    paths["png"] = png
    return paths


def failure_note(exc, paths):
    """Text of ``NAME_FAILED.txt``: the error, when and in which mode it happened, where the
    partial results are and the last good state (from the error, else the last result sample)."""
    res = exc.result
    t = exc.time if exc.time is not None else res.t_end
    lines = [str(exc), "",
             f"failed at t = {t:.12g} s (last good time)",
             f"mode: {exc.mode if exc.mode is not None else 'unknown'}",
             f"The files {', '.join(sorted(paths.values()))} hold the results up to "
             f"t = {res.t_end:.12g} s.", ""]
    state = exc.state
    if state:
        lines.append(f"last good state (t = {t:.12g} s):")
    else:
        state = {n: float(res[n][-1]) for n in res.names}
        lines.append(f"last good state (the last result sample, t = {res.t_end:.12g} s):")
    w = max((len(n) for n in state), default=0)
    lines += [f"  {n:<{w}} = {v!r}" for n, v in sorted(state.items())]
    return "\n".join(lines) + "\n"

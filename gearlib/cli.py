"""Command line: ``gearlib list | params | run`` (and the analysis commands of later modules).

    gearlib run SYSTEM [--scenario NAME] [--set NAME=VALUE ...] --out DIR
    gearlib list
    gearlib params SYSTEM [--json]

``--set`` takes a parameter name as ``gearlib params`` lists it and a value in the parameter's
unit, or with an explicit unit in brackets: ``--set J_L=96.06[ozf.in.s2]``.
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import os
import sys

from .errors import GearlibError, SimulationError
from .results import write_columns
from .settings import parse_sets

def _writable(out):
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise GearlibError(f"cannot create the output directory {out!r}: {exc.strerror}; "
                           f"choose another --out directory") from None
    probe = os.path.join(out, ".gearlib_write_test")
    try:
        with open(probe, "w") as fh:
            fh.write("")
        os.remove(probe)
    except OSError as exc:
        raise GearlibError(f"cannot write to the output directory {out!r}: {exc.strerror}; "
                           f"choose another --out directory") from None


def cmd_list(args):
    from .registry import systems
    for name, spec in sorted(systems().items()):
        print(f"{name}: {spec.description}")
        for sname, sc in spec.scenarios.items():
            mark = " (default)" if sname == spec.default_scenario else ""
            print(f"    --scenario {sname}{mark}: {sc.description}")
    return 0


def parameter_table(spec, model=None):
    from .flatten import FlatSystem
    flat = FlatSystem(model if model is not None else spec.build())
    rows = []
    for name, _, value, par in flat.free:
        fixed = next((why for pat, why in spec.fixed.items() if fnmatch.fnmatchcase(name, pat)),
                     None) or par.owner.unused_parameters().get(par.name)
        rows.append({
            "name": name,
            "value": value,
            "unit": spec.units.get(name, par.spec.unit),
            "description": par.spec.description,
            "source": spec.sources.get(name, ""),
            "settable": fixed is None,
            "not_settable_because": fixed or "",
        })
    return rows, flat


def cmd_params(args):
    from .registry import get
    spec = get(args.system)
    rows, _ = parameter_table(spec)
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        print()
        return 0
    w = max(len(r["name"]) for r in rows) if rows else 4
    for r in rows:
        v = "(not set)" if r["value"] is None else f"{r['value']:.6g}"
        src = f"  [{r['source']}]" if r["source"] else ""
        fixed = "" if r["settable"] else f"  (not settable: {r['not_settable_because']})"
        print(f"{r['name']:<{w}}  {v:>12} {r['unit']:<10} {r['description']}{src}{fixed}")
    return 0


def run_system(spec, scenario, sets, out, sim_options=None, extra=None):
    """Build, simulate and write ``DIR/<name>.csv``, ``<name>_events.csv``, ``<name>.png``."""
    from .simulate import Simulator
    _writable(out)
    model = spec.build()
    opts = dict(spec.simulator_options)
    opts.update(sim_options or {})
    sim = Simulator(model, **opts)
    params = parse_sets(sets, sim.flat)
    sim.flat.parameter_values(params)  # validates names and values before running
    name = scenario.name
    paths = {}
    try:
        res = scenario.run(sim, params, **(extra or {}))
    except SimulationError as exc:
        if exc.result is not None and len(exc.result.time):
            paths = _write(exc.result, scenario, out, name, spec)
            note = os.path.join(out, f"{name}_FAILED.txt")
            with open(note, "w") as fh:
                fh.write(failure_note(exc, paths))
            paths["note"] = note
        exc.paths = paths
        raise
    paths = _write(res, scenario, out, name, spec)
    return res, paths


def failure_note(exc, paths):
    """Text of ``<name>_FAILED.txt``: the error, when and in which mode it happened, where the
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


def _write(res, scenario, out, name, spec):
    paths = {}
    cols = scenario.columns(res) if scenario.columns else None
    csv_path = os.path.join(out, f"{name}.csv")
    if cols is None:
        res.to_csv(csv_path)
    else:
        write_columns(csv_path, res.time, cols)
    paths["csv"] = csv_path
    paths["events"] = res.events_to_csv(os.path.join(out, f"{name}_events.csv"))
    png = os.path.join(out, f"{name}.png")
    if scenario.figure:
        scenario.figure(res, png)
    else:
        import matplotlib
        matplotlib.use("Agg")
        fig = res.plot(*list(cols or res.names)[:6])
        fig.suptitle(f"{spec.name}: {scenario.name}", fontsize=10)
        fig.savefig(png, dpi=120)
        import matplotlib.pyplot as plt
        plt.close(fig)
    paths["png"] = png
    return paths


def cmd_run(args):
    from .registry import get
    spec = get(args.system)
    scenario = spec.scenario(args.scenario)
    extra = {}
    if getattr(args, "profile", None):
        extra["profile"] = args.profile
    try:
        res, paths = run_system(spec, scenario, args.set, args.out, extra=extra)
    except SimulationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        for k, p in sorted(getattr(exc, "paths", {}).items()):
            print(f"partial {k}: {p}", file=sys.stderr)
        return 1
    print(f"{spec.name} / {scenario.name}: {len(res.time)} samples to t = {res.t_end:g} s, "
          f"{len(res.events)} mode switches")
    for k in ("csv", "events", "png"):
        print(f"wrote {paths[k]}")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="gearlib", description="Acausal drivetrain simulation on CasADi")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="simulate a system scenario and write CSV, events and a PNG")
    r.add_argument("system")
    r.add_argument("--scenario", default=None)
    r.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    r.add_argument("--out", required=True, metavar="DIR")
    r.add_argument("--profile", default=None, metavar="JSON",
                   help="clutch schedule from gearlib optimise (optimal_profile.json)")
    r.set_defaults(func=cmd_run)
    lst = sub.add_parser("list", help="list systems and scenarios")
    lst.set_defaults(func=cmd_list)
    pa = sub.add_parser("params", help="list the settable parameters of a system")
    pa.add_argument("system")
    pa.add_argument("--json", action="store_true")
    pa.set_defaults(func=cmd_params)
    for hook in _extensions():
        hook(sub)
    return p


def _extensions():
    """Sub-commands contributed by analysis modules (sensitivity, optimise), if present."""
    hooks = []
    for mod in ("gearlib.sensitivity", "gearlib.optimise"):
        try:
            m = __import__(mod, fromlist=["add_cli"])
        except ImportError:
            continue
        if hasattr(m, "add_cli"):
            hooks.append(m.add_cli)
    return hooks


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except GearlibError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

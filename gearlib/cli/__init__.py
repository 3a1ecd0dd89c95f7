"""The command line ``gearlib``: one module per subcommand.

    gearlib list                                   systems and their scenarios
    gearlib params SYSTEM [--json]                 parameters: value, unit, source, settable?
    gearlib run SYSTEM [options] --out DIR         simulate; CSV, events CSV, column notes, PNG
    gearlib sensitivity SYSTEM --of OUT --wrt P    exact derivatives through the events
    gearlib optimise SYSTEM --objective NAME ...   clutch schedule optimisation (IPOPT)
    gearlib calibrate SYSTEM [--params P,...]      least-squares fit to the paper's timings
    gearlib sweep SYSTEM --grid/--sample ... --out DIR   many runs over a design, on Dask

``SYSTEM`` is a name ``gearlib list`` shows or a model file, ``path/to/model.py:build`` (a
function returning a :class:`gearlib.Model`; then ``--t-end`` gives the run's end).

Exit codes (:data:`EXIT`): 0 success; 1 the simulation failed (the results up to the failure
are written, with a ``*_FAILED.txt`` note; a sweep: every run failed); 2 bad input (nothing is
written); 3 an optimisation or calibration that did not converge or is infeasible (its best
point is written, its JSON says why); 130 a sweep interrupted (its rows so far are kept).
"""
from __future__ import annotations

import argparse
import sys

from ..errors import GearlibError, SimulationError

#: exit codes of every subcommand
EXIT = {"ok": 0, "simulation": 1, "input": 2, "not_converged": 3, "interrupted": 130}


def build_parser() -> argparse.ArgumentParser:
    from . import calibrate, info, optimise, run, sensitivity, sweep
    p = argparse.ArgumentParser(
        prog="gearlib", description="Acausal drivetrain simulation on CasADi.",
        epilog="Exit codes: 0 success, 1 simulation failure (partial results written), 2 bad "
               "input (nothing written), 3 optimisation or calibration not converged or "
               "infeasible (best point written). 'gearlib COMMAND --help' documents each "
               "command with examples.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (info, run, sensitivity, optimise, calibrate, sweep):
        module.add_parser(sub)
    return p


def main(argv=None) -> int:
    """Run the command line; returns the exit code (:data:`EXIT`)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except SimulationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        for k, path in sorted(getattr(exc, "paths", {}).items()):
            print(f"partial {k}: {path}", file=sys.stderr)
        return EXIT["simulation"]
    except GearlibError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT["input"]


if __name__ == "__main__":
    sys.exit(main())

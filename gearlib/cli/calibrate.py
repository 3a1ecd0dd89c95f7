"""``gearlib calibrate``: fit a system's parameters to measured timings by least squares.

For the Chariot: the paper's four shift timings (the upshift output responds at ~3.8 s and
settles at ~5.5 s, the downshift at ~3.3 s and ~3.8 s), fitted by Levenberg-Marquardt in the
logarithms of the parameters with exact Jacobians through every mode switch. Prints the table
of fitted values, uncertainties and plausibility; ``--json`` writes the whole report. Exit code
3 when the fit stopped at its iteration limit (the report is written, its ``status`` says so).
"""
from __future__ import annotations

import json
import sys

from ..errors import GearlibError
from . import EXIT
from .common import add_command, add_sets, add_system, check_output_file, system

EXAMPLES = [
    "gearlib calibrate chariot --params h_eff,kp,kI --json cal.json",
    "gearlib calibrate chariot --params h_eff --targets 0,1 --max-iter 5",
]


def add_parser(sub):
    p = add_command(sub, "calibrate", "fit parameters to the paper's shift timings",
                    __doc__.split("\n\n", 1)[1], EXAMPLES)
    add_system(p, scenario=False)
    p.add_argument("--params", default=None, metavar="NAME[,NAME...]",
                   help="the parameters to fit (default: the system's choice; Chariot: "
                        "h_eff,kp,kI)")
    p.add_argument("--targets", default="all", metavar="I[,I...]",
                   help="indices of the timings to fit (Chariot: 0-3), or 'all'")
    p.add_argument("--max-iter", type=int, default=20, metavar="N",
                   help="Levenberg-Marquardt iterations at most (default 20)")
    add_sets(p)
    p.add_argument("--json", default=None, metavar="FILE", help="write the report as JSON")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args):
    from ..settings import parse_sets
    from ..flatten import FlatSystem
    spec = system(args.system)
    if spec.calibrate is None:
        raise GearlibError(f"system {spec.name!r} has no calibration (the Chariot has)")
    if args.max_iter < 1:
        raise GearlibError(f"--max-iter {args.max_iter}: give at least 1 iteration")
    if args.json:
        check_output_file(args.json)
    sets = parse_sets(args.set, FlatSystem(spec.build()))
    params = None if args.params is None else \
        [s.strip() for s in args.params.split(",") if s.strip()]
    rep, text = spec.calibrate(params=params, targets=args.targets, max_iter=args.max_iter,
                               sets=sets, log=lambda s: print(s, file=sys.stderr, flush=True))
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rep, fh, indent=1)
        print(f"wrote {args.json}")
    if rep["status"] == "maximum iterations":
        print(f"not converged: {rep['why']}")
        return EXIT["not_converged"]
    return 0

"""``gearlib optimise``: optimise a scenario's clutch schedule with IPOPT and exact gradients.

Writes ``DIR/optimal_profile.json`` (knots before and after, objective with its unit,
constraints, IPOPT's status, whether the result converged and is feasible, and why not) and
``DIR/optimal_profile.png``. Exit code 3 when IPOPT did not converge or the returned schedule
violates a constraint; the best point found is written either way.
"""
from __future__ import annotations

from ..errors import GearlibError
from . import EXIT
from .common import add_command, add_sets, add_system, check_output_folder, system

EXAMPLES = [
    "gearlib optimise chariot --objective energy --deadline 5.5 --out opt",
    "gearlib optimise chariot --scenario downshift --objective smoothness --knots 4 --out opt",
    "gearlib run chariot --profile opt/optimal_profile.json --out out   # run the result",
]


def add_parser(sub):
    from ..registry import systems
    objectives = {}
    for spec in systems().values():
        objectives.update(spec.objectives)
    listed = "\n".join(f"  {k}: {v}" for k, v in objectives.items())
    p = add_command(sub, "optimise", "optimise a clutch schedule with IPOPT and exact gradients",
                    __doc__.split("\n\n", 1)[1] + "\n\nobjectives:\n" + listed, EXAMPLES)
    add_system(p)
    p.add_argument("--objective", required=True, metavar="NAME",
                   help="what to minimise: " + ", ".join(objectives))
    p.add_argument("--deadline", type=float, default=None, metavar="S",
                   help="the shift must be complete (on-coming clutch locked) by this time [s]")
    p.add_argument("--knots", type=int, default=3, metavar="K",
                   help="knots of each clutch voltage profile (>= 2; default 3)")
    p.add_argument("--max-iter", type=int, default=30, metavar="N",
                   help="IPOPT iterations at most (default 30)")
    add_sets(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the files")
    p.set_defaults(func=cmd_optimise)


def cmd_optimise(args):
    from ..settings import parse_sets
    spec = system(args.system)
    if spec.optimise is None:
        raise GearlibError(f"system {spec.name!r} has no schedule optimisation")
    sc = spec.scenario(args.scenario)
    if args.objective not in spec.objectives:
        from ..errors import did_you_mean
        raise GearlibError(f"unknown objective {args.objective!r} for {spec.name}"
                           + did_you_mean(args.objective, spec.objectives)
                           + f"; choose one of {', '.join(spec.objectives)}")
    if args.knots < 2:
        raise GearlibError(f"--knots {args.knots}: a profile needs at least 2 knots")
    if args.max_iter < 1:
        raise GearlibError(f"--max-iter {args.max_iter}: give at least 1 iteration")
    if args.deadline is not None and not args.deadline > 0:
        raise GearlibError(f"--deadline {args.deadline:g}: give a time in seconds, > 0")
    check_output_folder(args.out)
    from ..flatten import FlatSystem
    parse_sets(args.set, FlatSystem(spec.build()))  # names and values, before running
    result = spec.optimise(sc.name, objective=args.objective, deadline=args.deadline,
                           knots=args.knots, max_iter=args.max_iter, sets=args.set, out=args.out)
    unit = result.get("objective_unit", "")
    print(f"objective {args.objective} [{unit}]: {result['objective_before']:.6g} -> "
          f"{result['objective_after']:.6g} in {result['iterations']} iterations "
          f"({result['status']})")
    for v in result["paths"].values():
        print(f"wrote {v}")
    if not (result["converged"] and result["feasible"]):
        print(f"not converged or infeasible: {result['why']}")
        return EXIT["not_converged"]
    return 0

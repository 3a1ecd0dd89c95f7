"""``gearlib sweep SYSTEM --grid/--sample ... --out DIR``: many runs of a system over a design
(full-factorial grid, Monte Carlo, Latin hypercube or Sobol), on a Dask cluster, in one table.

Inputs: ``--grid NAME=START:STOP:N[unit]`` (evenly spaced, all combinations) and ``--sample
NAME=DIST(ARGS)[unit]`` with ``--samples N`` and ``--design``: uniform(low,high),
normal(mean,std), truncnormal(mean,std,low,high), lognormal(median,sigma) (sigma of ln x).
Metrics: the system's named metrics (default: all; 'gearlib sweep SYSTEM --list-metrics') or
any output of 'gearlib sensitivity --of' (NAME@T, int:NAME@A:B, max:/min:, cross:, event:);
``--gradients`` adds their exact derivatives w.r.t. the inputs (and DGSM measures).

Files in DIR: sweep.parquet and sweep.csv (a row per run: inputs, metrics, gradients, status,
error, wall time, worker), sweep.json (the definition), parts/ (rows as they arrive: an
interrupted sweep continues with --resume), scatter.png, histograms.png (sampled designs),
sobol.csv/.png (--design sobol), dgsm.csv (--gradients). A failed run is a row with its error.
Exit codes: 0 the sweep is complete (failed runs are rows), 1 every run failed, 2 bad input
(nothing written), 130 interrupted by Ctrl-C or SIGTERM (the rows so far are kept).
"""
from __future__ import annotations

from ..errors import GearlibError
from .common import add_command, add_sets, add_simulation, add_system, check_output_folder

EXAMPLES = [
    "gearlib sweep chariot --grid T_Lset=100:400:4[lb.in] --grid h_eff=0.5:1.5:3 --out sw",
    "gearlib sweep chariot --sample 'mu_k=normal(0.3,0.01)' --samples 200 --design lhs "
    "--metric clutch_heat_J --metric output_settles_s --gradients --out mc",
    "gearlib sweep chariot --sample 'kp=uniform(0.5,2)' --sample 'h_eff=uniform(0.8,1.2)' "
    "--design sobol --samples 256 --out sobol",
    "gearlib sweep my_model.py:build --t-end 2 --grid J2.J=0.5:2:4 --metric J2.w@1.0 --out sw",
    "gearlib sweep chariot --grid kp=0.5:2:8 --out sw --resume      # after an interruption",
    "gearlib sweep chariot --grid kp=0.5:2:8 --scheduler tcp://10.0.0.5:8786 --out sw",
]


def add_parser(sub):
    p = add_command(sub, "sweep", "many runs over a design (grid, Monte Carlo, LHS, Sobol) "
                                  "on Dask, in one table",
                    __doc__.split("\n\n", 1)[1], EXAMPLES)
    add_system(p)
    p.add_argument("--grid", action="append", default=[], metavar="NAME=START:STOP:N[unit]",
                   help="an input on N evenly spaced values; several: all combinations")
    p.add_argument("--sample", action="append", default=[], metavar="NAME=DIST(ARGS)[unit]",
                   help="an input drawn from a distribution (see above); repeatable")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="points of the sampled design (sobol: N (d + 2) runs, N a power of 2)")
    p.add_argument("--design", choices=("mc", "lhs", "sobol"), default="mc",
                   help="how --sample inputs are drawn: mc (independent), lhs (Latin "
                        "hypercube), sobol (Saltelli's design for Sobol indices); default mc")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled design (default 0)")
    p.add_argument("--metric", action="append", default=[], metavar="NAME|OUTPUT",
                   help="a named metric of the system or an output (see above); repeatable")
    p.add_argument("--list-metrics", action="store_true",
                   help="list the system's named metrics and exit")
    p.add_argument("--gradients", action="store_true",
                   help="exact derivatives of the functional metrics w.r.t. the inputs")
    add_sets(p)
    add_simulation(p)
    p.add_argument("--out", default=None, metavar="DIR", help="folder for the table and figures")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: make only the runs without a row")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of a local Dask cluster (default: one per core; "
                        "0: every run in this process, without Dask)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="use the Dask cluster of this scheduler (tcp://host:8786) instead")
    p.add_argument("--batch", type=int, default=None, metavar="N",
                   help="runs per Dask task (default: chosen from a pilot run's cost)")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args):
    from .common import system
    if args.list_metrics:
        return _list_metrics(system(args.system))
    _check(args)
    from ..sweeps import sweep
    try:
        table = sweep(args.system, scenario=args.scenario, grid=args.grid, sample=args.sample,
                      samples=args.samples, design=args.design, seed=args.seed,
                      metrics=args.metric, gradients=args.gradients, sets=args.set,
                      t_end=args.t_end, rtol=args.rtol, out=args.out, resume=args.resume,
                      workers=args.workers, scheduler=args.scheduler, batch=args.batch)
    except KeyboardInterrupt:
        print(f"\ninterrupted: the rows made so far are in {args.out}; the same command with "
              f"--resume continues the sweep")
        from . import EXIT
        return EXIT["interrupted"]
    failed = int((table["status"] != "ok").sum())
    print(f"{len(table)} runs, {failed} failed: {args.out}/sweep.parquet, {args.out}/sweep.csv")
    for msg, n in table.loc[table["status"] != "ok", "error"].value_counts().head(5).items():
        print(f"  {n} x {msg}")
    return 1 if len(table) and failed == len(table) else 0


def _check(args):
    if args.out is None:
        raise GearlibError("give --out DIR, the folder for the sweep's table and figures")
    check_output_folder(args.out)
    if args.workers is not None and args.workers < 0:
        raise GearlibError(f"--workers {args.workers}: give 0 (this process) or more")
    if args.batch is not None and args.batch < 1:
        raise GearlibError(f"--batch {args.batch}: give 1 or more runs per task")
    if args.workers is not None and args.scheduler:
        raise GearlibError("--workers starts a local cluster, --scheduler uses another: give one")


def _list_metrics(spec):
    if not spec.metrics:
        print(f"{spec.name} has no named metrics; give outputs such as NAME@T or "
              f"max:NAME@A:B (gearlib sensitivity --help)")
        return 0
    w = max(len(n) for n in spec.metrics)
    for name, m in spec.metrics.items():
        grad = " (has gradients)" if m.spec else ""
        print(f"{name:<{w}}  [{m.unit}] {m.description}{grad}")
    return 0

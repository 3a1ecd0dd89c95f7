"""gearlib benchmarks: ``python -m benchmarks`` from the repository root.

Cases (``--cases``, default all):

- ``chariot``: the Chariot up- and downshift (8 s, rtol 1e-7): agreement with the hand-written
  SciPy model (``benchmarks/scipy_chariot.py``, Radau and BDF) first, then warm wall times,
  real-time factors and speed-ups from interleaved repetitions, with and without CasADi JIT,
  and an instrumented run (IDAS steps, IDAS / Python split);
- ``ttfr``: time to first result in a fresh process (``benchmarks/first_result.py``);
- ``sens``: forward sensitivities (5 parameters) and the adjoint gradient (20 parameters) as
  multiples of a plain run, at rtol 1e-10 (the sensitivity CLI's) and 1e-7;
- ``scaling``: synthetic drivetrains of N inertias (``benchmarks/synthetic.py``): build and
  simulation time against N with fitted exponents;
- ``output``: output size, peak memory and CSV time of long and stiff runs, each in a fresh
  process (``benchmarks/long_run.py``: 1000 s of two inertias, 1 s of a stiff undamped shaft);
- ``sweep``: a 24-run Chariot upshift sweep on 1 and 2 Dask workers: throughput, speed-up,
  start-up, and the per-run overhead against plain warm runs (``benchmarks/sweep_case.py``);
- ``optimise``: the Chariot upshift schedule optimisation (``benchmarks/optimise_case.py``:
  least clutch heat, lock-up by 6.5 s, 3 knots per clutch, at most 8 IPOPT iterations).

Prints a markdown table and writes ``benchmarks/results.json`` (a list of records ``{"case",
"metric", "value", "unit"}``; medians also carry ``"spread"`` = [min, max] and ``"n"``).
``--quick`` runs everything small (one repetition, shortened horizons, N = 10, one IPOPT
iteration), to check that the suite works, not to measure.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

from .harness import Records

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
ALL = ("chariot", "ttfr", "sens", "scaling", "output", "sweep", "optimise")


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(ALL),
                    help=f"comma-separated subset of {', '.join(ALL)} (default: all)")
    ap.add_argument("--reps", type=int, default=5, help="repetitions of the Chariot timings")
    ap.add_argument("--ttfr-reps", type=int, default=3, help="fresh processes per scenario")
    ap.add_argument("--sens-reps", type=int, default=3, help="repetitions of the sensitivity timings")
    ap.add_argument("--scaling-reps", type=int, default=3, help="repetitions per drivetrain size")
    ap.add_argument("--sizes", default="10,50,100,500", help="drivetrain sizes N (inertias)")
    ap.add_argument("--no-jit", action="store_true", help="skip the CasADi JIT variants")
    ap.add_argument("--no-scipy", action="store_true", help="skip the SciPy baseline")
    ap.add_argument("--scenarios", default="upshift,downshift", help="Chariot scenarios")
    ap.add_argument("--t-end", type=float, default=None,
                    help="horizon of the Chariot runs [s] (default: the scenarios' 8 s)")
    ap.add_argument("--quick", action="store_true",
                    help="tiny sizes for a smoke test: 1 repetition, the upshift to 4.2 s only, "
                         "N = 10, no JIT, sensitivities at rtol 1e-7 only, 1 IPOPT iteration")
    ap.add_argument("--opt-max-iter", type=int, default=None,
                    help="IPOPT iterations of the optimisation case (default 8; --quick: 1)")
    ap.add_argument("--out", default=os.path.join(HERE, "results.json"), help="JSON output file")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    args.cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in args.cases if c not in ALL]
    if bad:
        ap.error(f"unknown case(s) {', '.join(bad)}; cases are {', '.join(ALL)}")
    args.sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    args.scenarios = tuple(s.strip() for s in args.scenarios.split(",") if s.strip())
    if args.quick:
        args.scenarios = ("upshift",)
        args.reps = args.ttfr_reps = args.sens_reps = args.scaling_reps = 1
        args.sizes = [10]
        args.no_jit = True
        args.t_end = args.t_end or 4.2
        if args.opt_max_iter is None:
            args.opt_max_iter = 1
    return args


def meta(rec, args, started):
    def git(*a):
        try:
            return subprocess.run(["git", *a], capture_output=True, text=True, cwd=ROOT,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""
    import casadi
    import numpy
    import scipy
    rec.add("meta", "git_commit", git("rev-parse", "--short", "HEAD"), "")
    dirty = [ln[3:] for ln in git("status", "--porcelain").splitlines()
             if ln[3:].startswith(("gearlib/", "systems/", "components/"))]
    rec.add("meta", "modified_library_files", ", ".join(dirty) or "none", "",
            note="uncommitted changes in the library at the time of the run")
    rec.add("meta", "versions", f"python {platform.python_version()}, casadi "
            f"{casadi.__version__}, numpy {numpy.__version__}, scipy {scipy.__version__}", "")
    rec.add("meta", "machine", f"{platform.machine()}, {os.cpu_count()} cpus", "")
    rec.add("meta", "load_average_start", round(os.getloadavg()[0], 2), "1",
            note="1-min load average when the run started (the machine is shared)")
    rec.add("meta", "options", " ".join(sys.argv[1:]) or "(defaults)", "")
    rec.add("meta", "started", time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)), "")


def output_case(rec, log, t_end):
    """benchmarks/long_run.py's cases, each in a fresh interpreter (peak memory is per process)."""
    import json
    for case in ("two_inertias", "stiff_shaft"):
        log(f"[output] {case}")
        out = subprocess.run([sys.executable, os.path.join(HERE, "long_run.py"), case,
                              "--t-end", str(t_end)], capture_output=True, text=True, cwd=ROOT)
        if out.returncode:
            raise RuntimeError(f"long_run.py {case} failed:\n{out.stderr[-2000:]}")
        r = json.loads(out.stdout.strip().splitlines()[-1])
        if case == "two_inertias":
            tag = f"output_two_inertias_{r['t_end']:g}s"
            rec.add(tag, "samples", r["samples"], "1")
            rec.add(tag, "signals", r["signals"], "1")
            rec.add(tag, "peak_rss_mb", r["rss_after_csv_mb"], "MB",
                    note="process peak after the run and writing every signal to CSV",
                    target="<= 100 MB", met=r["rss_after_csv_mb"] <= 100)
            rec.add(tag, "peak_rss_after_run_mb", r["rss_after_run_mb"], "MB")
            rec.add(tag, "rss_before_run_mb", r["rss_before_mb"], "MB",
                    note="after imports, the model built and a 1-s warm-up run")
            rec.add(tag, "sim_s", r["sim_s"], "s")
            rec.add(tag, "csv_s", r["csv_s"], "s")
            rec.add(tag, "csv_x_sim", r["csv_s"] / r["sim_s"], "1", target="<= 1",
                    met=r["csv_s"] <= r["sim_s"])
            rec.add(tag, "csv_mb", r["csv_mb"], "MB")
        else:
            rec.add("output_stiff_shaft_1s", "samples", r["samples"], "1",
                    note="dt 1e-3: 1001 grid points plus events", target="<= 2000 + events",
                    met=r["samples"] <= 2000 + 2 * r["events"])
            rec.add("output_stiff_shaft_1s", "sim_s", r["sim_s"], "s")


def optimise_case(rec, log, max_iter=None):
    """The upshift optimisation, when the library provides an entry point for it."""
    try:
        from .optimise_case import MAX_ITER, optimise
    except ImportError as exc:
        log(f"[optimise] skipped: {exc}")
        rec.add("optimise", "skipped", True, "bool", note=f"ImportError: {exc}")
        return
    optimise(rec, max_iter=MAX_ITER if max_iter is None else max_iter, log=log)


def main(argv=None):
    args = parse_args(argv)
    # measured on CasADi's virtual machine unless a case says "jit" (compiled integrators from a
    # cache would make a run's numbers depend on the runs before it)
    os.environ.setdefault("GEARLIB_JIT", "off")
    import shutil
    import tempfile
    cache = tempfile.mkdtemp(prefix="gearlib_bench_jit_")  # the JIT cases start from a cold cache
    os.environ["GEARLIB_CACHE_DIR"] = cache
    try:
        return _main(args)
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def _main(args):
    log = (lambda *a: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    started = time.time()
    rec = Records()
    meta(rec, args, started)
    if "chariot" in args.cases:
        from .chariot_cases import chariot
        chariot(rec, reps=args.reps, jit=not args.no_jit, t_end=args.t_end,
                scipy=not args.no_scipy, scenarios=args.scenarios, log=log)
    if "ttfr" in args.cases:
        from .chariot_cases import first_result
        first_result(rec, reps=args.ttfr_reps, jit=not args.no_jit, t_end=args.t_end,
                     scenarios=args.scenarios, log=log)
    if "sens" in args.cases:
        from .sens_cases import sensitivities
        sensitivities(rec, reps=args.sens_reps, scenarios=args.scenarios,
                      tolerances=(1e-7,) if args.quick else (1e-10, 1e-7), t_end=args.t_end, log=log)
    if "scaling" in args.cases:
        from .scaling import scaling
        scaling(rec, sizes=args.sizes, reps=args.scaling_reps, log=log)
    if "output" in args.cases:
        output_case(rec, log, t_end=10.0 if args.quick else 1000.0)
    if "sweep" in args.cases:
        from .sweep_case import sweep_case
        sweep_case(rec, n_runs=4 if args.quick else 24, reps=1 if args.quick else 3,
                   t_end=args.t_end, log=log)
    if "optimise" in args.cases:
        optimise_case(rec, log, args.opt_max_iter)
    rec.add("meta", "load_average_end", round(os.getloadavg()[0], 2), "1")
    rec.add("meta", "total_wall_s", time.time() - started, "s")
    rec.write(args.out)
    print(rec.markdown())
    print(f"\nwrote {os.path.relpath(args.out)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Profiles behind docs/performance.md: ``python -m benchmarks.profiles WHAT``.

- ``steps``: where the Chariot's IDAS steps go (per mode, per half second of simulated time,
  near the lock-ups, in event location), SciPy's step counts for the same runs, and how the
  step count responds to the tolerances, the BDF order and (as a diagnosis only, not a proposed
  change of the model) the shaft damping and the Stribeck velocity;
- ``warm``: pyinstrument of warm Chariot runs (IDAS against Python);
- ``ttfr``: pyinstrument of the first result (build and first run; gearlib's imports included);
- ``sens``: pyinstrument of a warm 20-parameter adjoint gradient and 5-parameter forward
  sensitivities of the Chariot output speed at rtol 1e-7;
- ``scaling``: per-function cost of flattening, the mode-independent reduction and one mode's
  reduction at two drivetrain sizes (cProfile), with the growth exponent of every function that
  matters, to find super-linear code.

Every command prints markdown (or pyinstrument's text) to stdout; docs/performance.md quotes
them. The profiles are measurements of the library as it is; none changes it.
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import sys
import time
from collections import defaultdict

from .harness import simulate_module


def _chariot_sim(**opts):
    from gearlib.simulate import Simulator
    from gearlib.systems.chariot import model
    o = dict(rtol=1e-7, atol=1e-9, dt=1e-3)
    o.update(opts)
    return Simulator(model.build(), **o)


def _record_calls(fn):
    """Run ``fn()`` recording (t, H, grid, mode, nsteps) of every IDAS call."""
    S = simulate_module()
    rec = []
    orig = S._Run.integrate

    def integrate(run, dae, t, H, X0, z, c, ts, grid=None, **kw):
        g = run.sim.grid if grid is None else grid
        out = orig(run, dae, t, H, X0, z, c, ts, grid, **kw)
        st = run.sim._outmaps[(dae.combo, "integrator", g)].buf.stats()
        rec.append((t, H, g, run.m.describe(dae.combo), st["nsteps"]))
        return out

    S._Run.integrate = integrate
    try:
        res = fn()
    finally:
        S._Run.integrate = orig
    return res, rec


def _near_lock(t, H, locks, near):
    """Whether the call over [t, t + H] overlaps the ``near`` seconds before a lock-up."""
    return any(t < L and t + H > L - near for L in locks)


def step_budget(name, near=0.05, bin_s=0.5, **opts):
    from gearlib.systems.chariot import scenarios
    sim = _chariot_sim(**opts)
    scenarios.run(name, sim)
    t0 = time.perf_counter()
    res, rec = _record_calls(lambda: scenarios.run(name, sim))
    wall = time.perf_counter() - t0
    locks = [e.time for e in res.events if e.to_mode == 0]
    per_mode = defaultdict(lambda: [0.0, 0])
    near_lock = locate = 0
    for t, H, g, mode, n in rec:
        if g == 1:
            locate += n
            continue
        if _near_lock(t, H, locks, near):
            near_lock += n
            continue
        per_mode[mode][0] += H
        per_mode[mode][1] += n
    total = sum(r[4] for r in rec)
    # steps per bin of simulated time (each call's steps spread evenly over its interval; the
    # calls are at most 0.2 s long, so a 0.5-s bin is resolved)
    bins = defaultdict(float)
    for t, H, _g, _mode, n in rec:
        if H <= 0:
            bins[int(t // bin_s)] += n
            continue
        a, b = t, t + H
        k = int(a // bin_s)
        while k * bin_s < b:
            lo, hi = max(a, k * bin_s), min(b, (k + 1) * bin_s)
            if hi > lo:
                bins[k] += n * (hi - lo) / H
            k += 1
    return dict(wall=wall, total=total, locate=locate, near_lock=near_lock, per_mode=dict(per_mode),
                events=len(res.events), w_end=float(res["output_speed_rpm"][-1]),
                calls=len(rec), bins=dict(bins), bin_s=bin_s, locks=locks,
                switches=[(e.time, e.component, e.from_mode, e.to_mode) for e in res.events])


def scipy_steps(name, method, rtol=1e-7):
    from scipy.integrate._ivp.base import OdeSolver
    from . import scipy_chariot as sc
    count = [0]
    orig = OdeSolver.step

    def step(self):
        count[0] += 1
        return orig(self)

    OdeSolver.step = step
    try:
        gb = sc.Gearbox()
        t0 = time.perf_counter()
        r = sc.Simulation(gb, method, rtol).run(name)
        wall = time.perf_counter() - t0
    finally:
        OdeSolver.step = orig
    return dict(steps=count[0], wall=wall, nfev=r.nfev, nlu=r.nlu, w_end=float(r.output_speed_rpm[-1]),
                events=r.n_switches)


def cmd_steps(args):
    for name in args.scenarios:
        b = step_budget(name)
        print(f"\n## {name}: {b['total']} IDAS steps in {b['calls']} integrator calls, "
              f"{b['wall']:.3f} s (warm, recorded), {b['events']} events")
        print(f"\nlock-ups at {', '.join(f'{L:.4f}' for L in b['locks'])} s")
        print(f"- event location (1-sample re-integrations): {b['locate']} steps")
        print(f"- in (other) integrator calls that overlap the 50 ms before a lock-up: "
              f"{b['near_lock']} steps")
        print("\nOther steps by mode:\n\n| mode | simulated time [s] | steps | mean step [s] |"
              "\n|---|---|---|---|")
        for mode, (T, n) in sorted(b["per_mode"].items(), key=lambda kv: -kv[1][1]):
            print(f"| {mode} | {T:.3f} | {n} | {T / n if n else math.nan:.2e} |")
        print("\nAll steps by simulated time:\n\n| t [s] | steps | share |\n|---|---|---|")
        for k in sorted(b["bins"]):
            n = b["bins"][k]
            w = b["bin_s"]
            print(f"| {k * w:.1f}-{(k + 1) * w:.1f} | {n:.0f} | {n / b['total']:.1%} |")
        print("\nSciPy, same run, rtol 1e-7:")
        for method in ("Radau", "BDF"):
            s = scipy_steps(name, method)
            print(f"- {method}: {s['steps']} steps, {s['nfev']} RHS evaluations, {s['nlu']} LU "
                  f"factorisations, {s['wall']:.2f} s ({1e3 * s['wall'] / s['steps']:.2f} ms/step)")
        print("\nVariants (gearlib, same run; 'near lock': steps of calls overlapping the 50 ms before a "
              "lock-up, event location excluded):\n\n| variant | steps | near lock | events | "
              "output speed at 8 s [rpm] | wall [s] |\n|---|---|---|---|---|---|")
        variants = [
            ("CLI: rtol 1e-7, atol 1e-9", {}, {}),
            ("atol 1e-7", {"atol": 1e-7}, {}),
            ("rtol 1e-6", {"rtol": 1e-6}, {}),
            ("BDF order <= 2 (A-stable)", {"solver_options": {"max_multistep_order": 2}}, {}),
            ("BDF order <= 3", {"solver_options": {"max_multistep_order": 3}}, {}),
            ("diagnosis: shaft damping xi_s x 100", {}, {"xi_s": 1e-3}),
            ("diagnosis: Stribeck velocity x 100", {}, {"Omega_stb": 0.1}),
        ]
        for label, opts, sets in variants:
            from gearlib.systems.chariot import scenarios
            sim = _chariot_sim(**opts)
            scenarios.run(name, sim, sets)
            t0 = time.perf_counter()
            res, rec = _record_calls(functools.partial(scenarios.run, name, sim, sets))
            wall = time.perf_counter() - t0
            locks = [e.time for e in res.events if e.to_mode == 0]
            nl = sum(r[4] for r in rec if r[2] != 1 and _near_lock(r[0], r[1], locks, 0.05))
            print(f"| {label} | {sum(r[4] for r in rec)} | {nl} | {len(res.events)} | "
                  f"{res['output_speed_rpm'][-1]:.5f} | {wall:.3f} |")


def _pyinstrument(fn, interval=0.0005):
    from pyinstrument import Profiler
    p = Profiler(interval=interval)
    p.start()
    fn()
    p.stop()
    return p.output_text(unicode=False, color=False, show_all=False)


def cmd_warm(args):
    from gearlib.systems.chariot import scenarios
    for name in args.scenarios:
        sim = _chariot_sim()
        scenarios.run(name, sim)
        print(f"\n## warm {name} (3 runs)\n")
        print(_pyinstrument(lambda name=name, sim=sim: [scenarios.run(name, sim) for _ in range(3)]))


def cmd_ttfr(args):
    import subprocess
    import os
    here = os.path.dirname(os.path.abspath(__file__))
    code = ("import sys; sys.path.insert(0, %r); from benchmarks.profiles import _ttfr_child; "
            "_ttfr_child(%r)")
    for name in args.scenarios:
        print(f"\n## first result, {name} (fresh process)\n")
        p = subprocess.run([sys.executable, "-c", code % (os.path.dirname(here), name)],
                           capture_output=True, text=True)
        print(p.stdout or p.stderr[-3000:])


def _ttfr_child(name):
    def go():
        from gearlib.simulate import Simulator
        from gearlib.systems.chariot import model, scenarios
        sim = Simulator(model.build(), rtol=1e-7, atol=1e-9, dt=1e-3)
        scenarios.run(name, sim)
    print(_pyinstrument(go, interval=0.001))


def cmd_sens(args):
    from .sens_cases import WRT5, WRT20, _plain, _sens, _simulator
    out = ("output_speed_rpm", 8.0)
    for name in args.scenarios:
        sim = _simulator(1e-7)
        _plain(sim, name, None)
        for label, wrt, mode in (("adjoint, 20 parameters", WRT20, "adjoint"),
                                 ("forward, 5 parameters", WRT5, "forward")):
            _sens(sim, name, out, wrt, mode, None)  # builds the derivative integrators
            t0 = time.perf_counter()
            _plain(sim, name, None)
            plain = time.perf_counter() - t0
            t0 = time.perf_counter()
            text = _pyinstrument(functools.partial(_sens, sim, name, out, wrt, mode, None),
                                 interval=0.001)
            wall = time.perf_counter() - t0
            print(f"\n## {name}: {label} of output_speed_rpm@8 (warm, rtol 1e-7): {wall:.2f} s "
                  f"under the profiler; a plain run just before: {plain:.3f} s\n")
            print(text)


def _where(path):
    """A profiled function's file, relative to the repository or site-packages."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if path.startswith(root + os.sep):
        return os.path.relpath(path, root)
    return path.split("site-packages" + os.sep)[-1]


def cmd_scaling(args):
    import cProfile
    import pstats
    from gearlib.components.friction import FREE
    from gearlib.flatten import FlatSystem
    from gearlib.simulate import Simulator
    from .synthetic import drivetrain
    sizes = args.sizes
    prof = {}
    for n in sizes:
        m = drivetrain(n)
        steps = {}
        p = cProfile.Profile()
        t0 = time.perf_counter()
        p.enable()
        flat = FlatSystem(m)
        p.disable()
        steps["flatten"] = (time.perf_counter() - t0, p)
        p = cProfile.Profile()
        t0 = time.perf_counter()
        p.enable()
        sim = Simulator(flat, rtol=1e-7, atol=1e-9)
        p.disable()
        steps["base reduction (Simulator)"] = (time.perf_counter() - t0, p)
        p = cProfile.Profile()
        t0 = time.perf_counter()
        p.enable()
        sim.modes.dae((FREE,) * len(sim.modes.elements))
        p.disable()
        steps["one mode's reduction"] = (time.perf_counter() - t0, p)
        prof[n] = steps
        print(f"N = {n}: " + ", ".join(f"{k} {v[0]:.3f} s" for k, v in steps.items())
              + " (under cProfile)")
    a, b = sizes[0], sizes[-1]
    span = math.log(b / a)
    for phase in prof[a]:
        sa = {k: v for k, v in pstats.Stats(prof[a][phase][1]).stats.items()}
        sb = {k: v for k, v in pstats.Stats(prof[b][phase][1]).stats.items()}
        top = max(v[3] for v in sb.values())
        rows = []
        for key, (_cc, nc, tt, ct, _) in sb.items():
            if key not in sa or ct < 0.03 * top:
                continue
            _, nca, tta, cta, _ = sa[key]
            rows.append((ct, key, nc, math.log(nc / nca) / span,
                         math.log(max(ct, 1e-9) / max(cta, 1e-9)) / span, tt))
        rows.sort(key=lambda r: -r[0])
        print(f"\n### {phase}: N = {a} -> {b}\n\n| function | cumulative [s] at N = {b} | "
              f"self [s] | calls | exponent of calls | exponent of time |\n|---|---|---|---|---|---|")
        for ct, key, nc, ec, et, tt in rows[:args.top]:
            fn = f"{_where(key[0])}:{key[1]} {key[2]}"
            print(f"| {fn} | {ct:.3f} | {tt:.3f} | {nc} | {ec:.2f} | {et:.2f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.profiles")
    ap.add_argument("what", choices=("steps", "warm", "ttfr", "sens", "scaling"))
    ap.add_argument("--scenarios", default="upshift,downshift")
    ap.add_argument("--sizes", default="100,500")
    ap.add_argument("--top", type=int, default=15)
    args = ap.parse_args(argv)
    args.scenarios = [s for s in args.scenarios.split(",") if s]
    args.sizes = [int(s) for s in args.sizes.split(",") if s]
    {"steps": cmd_steps, "warm": cmd_warm, "ttfr": cmd_ttfr, "sens": cmd_sens,
     "scaling": cmd_scaling}[args.what](args)


if __name__ == "__main__":
    main()

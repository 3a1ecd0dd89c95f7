"""Build and simulation time of synthetic drivetrains against their size (``synthetic.py``).

For each size ``n``: one discovery run (a fresh model simulated once, building its modes on the
way) gives the mode combinations the run visits and the integrators it needs. Then, in every
repetition, a fresh model is built in phases:

- ``model_s``: the components (Python objects, symbols, equations);
- ``flatten_s``: ``FlatSystem`` (connection sets, flat equations);
- ``simulator_s``: ``Simulator(...)`` (the mode-independent alias elimination);
- ``modes_s``: the per-mode reduced DAEs of every combination the run visits (the event loop
  builds a candidate's DAE to check it) and the IDAS integrators of the modes it integrates;
- ``build_s = flatten_s + simulator_s + modes_s``;
- ``first_run_s``: the first run after that (still builds the mapped output functions);
- ``sim_s``: a warm run (the median of the repetitions).

The growth exponents are least-squares slopes of log time against log n over all sizes, and
between the two largest sizes (the asymptotic trend).
"""
from __future__ import annotations

import gc

from .harness import fit_exponent, idas_counters, median, timed
from .synthetic import T_END, drivetrain

RTOL, ATOL = 1e-7, 1e-9
#: build and simulation time grow at most as N to this power (issue 21), fitted over the sizes
#: and between the two largest
MAX_EXPONENT = 1.2
PHASES = ("model_s", "flatten_s", "simulator_s", "modes_s", "build_s", "first_run_s", "sim_s")


def _simulator(flat):
    from gearlib.simulate import Simulator
    return Simulator(flat, rtol=RTOL, atol=ATOL, dt=1e-3)


def build_phases(n, combos, integrators):
    from gearlib.flatten import FlatSystem
    out = {}
    out["model_s"], m = timed(drivetrain, n)
    out["flatten_s"], flat = timed(FlatSystem, m)
    out["simulator_s"], sim = timed(_simulator, flat)

    def modes():
        for combo in combos:
            sim.modes.dae(combo)
        for combo, grid in integrators:
            sim.integrator(sim.modes.dae(combo), grid)

    out["modes_s"], _ = timed(modes)
    out["build_s"] = out["flatten_s"] + out["simulator_s"] + out["modes_s"]
    return out, sim


def scaling(rec, sizes=(10, 50, 100, 500), reps=3, log=print):
    from gearlib.flatten import FlatSystem
    table = {}
    for n in sizes:
        case = f"scaling_N{n}"
        # discovery: which modes and integrators a run of this model needs
        sim0 = _simulator(FlatSystem(drivetrain(n)))
        lazy_s, res0 = timed(sim0.run, T_END)
        combos = list(sim0.modes.built)
        integrators = list(sim0._integrators)
        dae0 = sim0.modes.dae(combos[0])
        log(f"[scaling] N={n}: {len(res0.events)} events, {len(combos)} modes built, "
            f"{len(integrators)} integrators; first run with lazy builds {lazy_s:.2f} s")
        rec.add(case, "events", len(res0.events), "1")
        rec.add(case, "modes_built", len(combos), "1",
                note="mode combinations whose DAE the run builds (visited and candidates)")
        rec.add(case, "integrators_built", len(integrators), "1")
        rec.add(case, "states", int(dae0.nx), "1", note="states of the initial mode")
        rec.add(case, "lazy_first_run_s", lazy_s, "s", n=1,
                note="discovery: Simulator built, then a run that builds every mode on first use")
        del sim0
        gc.collect()
        P = {k: [] for k in PHASES}
        sim = None
        for k in range(reps):
            phases, sim = build_phases(n, combos, integrators)
            phases["first_run_s"], _ = timed(sim.run, T_END)
            phases["sim_s"], res = timed(sim.run, T_END)
            for key, v in phases.items():
                P[key].append(v)
            log(f"[scaling] N={n} rep {k + 1}/{reps}: "
                + ", ".join(f"{a} {v:.3f}" for a, v in phases.items()))
            if k < reps - 1:
                del sim
                gc.collect()
        for key in PHASES:
            rec.add(case, key, None, "s", samples=P[key])
        with idas_counters(sim) as acc:
            wall, _ = timed(sim.run, T_END)
        rec.add(case, "idas_steps", int(acc["nsteps"]), "1")
        rec.add(case, "idas_share", acc["integrate_s"] / wall, "1", n=1,
                note=f"of a {wall:.3f} s warm run inside the IDAS calls")
        rec.add(case, "sim_us_per_step", 1e6 * wall / acc["nsteps"] if acc["nsteps"] else None,
                "us", n=1, note="warm-run wall / IDAS steps")
        table[n] = {key: median(P[key]) for key in PHASES}
        table[n]["steps"] = acc["nsteps"]
        table[n]["us_per_step"] = 1e6 * wall / acc["nsteps"] if acc["nsteps"] else None
        del sim
        gc.collect()
    if len(sizes) >= 2:
        ns = list(sizes)
        for key in PHASES + ("us_per_step", "steps"):
            ts = [table[n][key] for n in ns]
            e, resid = fit_exponent(ns, ts)
            e2, _ = fit_exponent(ns[-2:], ts[-2:])
            target = {}
            if key in ("build_s", "sim_s"):
                target = {"target": f"<= {MAX_EXPONENT:g}",
                          "met": bool(e <= MAX_EXPONENT and e2 <= MAX_EXPONENT)}
            rec.add("scaling", f"exponent_{key}", e, "1",
                    note=f"log-log least squares over N = {', '.join(map(str, ns))} (rms residual "
                         f"{resid:.2f}); {ns[-2]} -> {ns[-1]}: {e2:.2f}", **target)
    return rec

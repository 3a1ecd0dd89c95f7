"""Chariot up- and downshift: physics agreement with the SciPy baseline, then warm wall times,
real-time factors and speed-ups measured side by side, CasADi JIT, time to first result in a
fresh process, and an instrumented run that splits the wall time into IDAS and Python.

All at the CLI's tolerances (gearlib: ``rtol = 1e-7``, ``atol = 1e-9`` scaled by each state's
nominal value, 1 ms output spacing; SciPy: ``rtol = 1e-7`` with the baseline's own absolute
tolerances).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from .harness import idas_counters, median, timed

SCENARIOS = ("upshift", "downshift")
RTOL, ATOL, DT = 1e-7, 1e-9, 1e-3
T_END = 8.0
CODES = {"free": 2, "forward": 1, "backward": -1, "stuck": 0}
CLUTCH = {1: "clutch_low", 2: "clutch_high"}
# agreement criteria of the issue
MAX_SWITCH_DT = 1e-4        # s
MAX_SPEED_DIFF = 1e-3       # rpm, output speed at the end
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def gearlib_simulator(jit=False, rtol=RTOL, atol=ATOL):
    from gearlib.simulate import Simulator
    from gearlib.systems.chariot import model
    return Simulator(model.build(), rtol=rtol, atol=atol, dt=DT, jit=jit)


def run_gearlib(sim, name, t_end=None):
    from gearlib.systems.chariot import scenarios
    return scenarios.run(name, sim, t_end=t_end)


def scipy_gearbox(t_end=None):
    from . import scipy_chariot as sc
    return sc.Gearbox({"t_end": t_end} if t_end else None)


def run_scipy(gb, name, method, rtol=RTOL):
    from . import scipy_chariot as sc
    return sc.Simulation(gb, method, rtol).run(name)


# ---- physics agreement ------------------------------------------------------------------------
def gearlib_events(res):
    return [(e.time, e.component, e.from_mode, e.to_mode) for e in res.events]


def scipy_events(r):
    return [(t, CLUTCH[c], CODES[a], CODES[b]) for t, c, a, b in r.events]


def compare(ev_a, ev_b, t_a, w_a, t_b, w_b, t_end):
    """Switch counts, sequences, largest switch-time difference and output-speed differences
    (at the end and on a 1 ms grid) of two runs."""
    same_seq = [e[1:] for e in ev_a] == [e[1:] for e in ev_b]
    dts = [abs(a[0] - b[0]) for a, b in zip(ev_a, ev_b, strict=False)]
    grid = np.linspace(0.0, t_end, int(round(t_end / 1e-3)) + 1)
    dw = np.abs(np.interp(grid, t_a, w_a) - np.interp(grid, t_b, w_b))
    out = {"switches_a": len(ev_a), "switches_b": len(ev_b), "same_sequence": bool(same_seq),
           "max_switch_dt_s": max(dts) if dts else 0.0,
           "speed_diff_end_rpm": abs(float(w_a[-1]) - float(w_b[-1])),
           "speed_diff_max_rpm": float(np.max(dw))}
    out["agree"] = bool(out["switches_a"] == out["switches_b"] and same_seq
                        and out["max_switch_dt_s"] <= MAX_SWITCH_DT
                        and out["speed_diff_end_rpm"] <= MAX_SPEED_DIFF)
    return out


def agreement(rec, name, g, scipy_runs, ref=None, t_end=T_END, label="gearlib"):
    """Records of gearlib (``g``) against each SciPy run and, with ``ref`` (a tight-tolerance
    gearlib run), the error of every run against the reference. Returns {method: agree}."""
    case = f"chariot_{name}"
    ok = {}
    ge = gearlib_events(g)
    rec.add(case, f"switches_{label}", len(ge), "1")
    for method, r in scipy_runs.items():
        c = compare(ge, scipy_events(r), g.time, g["output_speed_rpm"], r.time, r.output_speed_rpm,
                    t_end)
        m = method.lower()
        if label == "gearlib":
            rec.add(case, f"switches_scipy_{m}", c["switches_b"], "1")
        pre = f"{label}_vs_scipy_{m}"
        rec.add(case, f"{pre}_same_sequence", c["same_sequence"], "bool")
        rec.add(case, f"{pre}_max_switch_dt", c["max_switch_dt_s"], "s",
                target=f"<= {MAX_SWITCH_DT:g} s", met=c["max_switch_dt_s"] <= MAX_SWITCH_DT)
        rec.add(case, f"{pre}_speed_diff_end", c["speed_diff_end_rpm"], "rpm",
                target=f"<= {MAX_SPEED_DIFF:g} rpm", met=c["speed_diff_end_rpm"] <= MAX_SPEED_DIFF,
                note=f"output speed at {t_end:g} s")
        rec.add(case, f"{pre}_speed_diff_max", c["speed_diff_max_rpm"], "rpm",
                note="largest difference on a 1 ms grid (informative; spikes in the stick-slip)")
        rec.add(case, f"{pre}_agree", c["agree"], "bool",
                note="same switch count and sequence, switch times within 1e-4 s, end speed "
                     "within 1e-3 rpm")
        ok[method] = c["agree"]
    if ref is not None:
        re = gearlib_events(ref)
        runs = {label: (ge, g.time, g["output_speed_rpm"])}
        if label == "gearlib":
            runs.update({f"scipy_{m.lower()}": (scipy_events(r), r.time, r.output_speed_rpm)
                         for m, r in scipy_runs.items()})
        for who, (ev, t, w) in runs.items():
            c = compare(ev, re, t, w, ref.time, ref["output_speed_rpm"], t_end)
            rec.add(case, f"{who}_error_switch_dt", c["max_switch_dt_s"] if c["same_sequence"]
                    else None, "s", note="largest switch-time error against gearlib at rtol 1e-10"
                    + ("" if c["same_sequence"] else " (different switch sequence)"))
            rec.add(case, f"{who}_error_speed_end", c["speed_diff_end_rpm"], "rpm",
                    note="end output-speed error against gearlib at rtol 1e-10")
    return ok


# ---- the main Chariot case --------------------------------------------------------------------
def chariot(rec, reps=5, jit=True, t_end=None, scipy=True, scenarios=SCENARIOS, log=print):
    """Agreement, then ``reps`` interleaved repetitions of gearlib (warm, with and without JIT)
    and SciPy Radau and BDF, for both scenarios."""
    horizon = t_end or T_END
    sim = gearlib_simulator()
    simj = None
    for name in scenarios:
        case = f"chariot_{name}"
        log(f"[chariot] {name}: first run (builds the modes), reference, SciPy")
        first_s, g = timed(run_gearlib, sim, name, t_end)
        rec.add(case, "first_run_in_warm_process_s", first_s, "s",
                note="the first run in a process that had built the model (modes and integrators "
                     "built on the way); see ttfr_* for a fresh process")
        ref = run_gearlib(gearlib_simulator(rtol=1e-10, atol=1e-12), name, t_end)
        gb = scipy_gearbox(t_end)
        scipy_runs = {}
        if scipy:
            for method in ("Radau", "BDF"):
                scipy_runs[method] = run_scipy(gb, name, method)
        agree = agreement(rec, name, g, scipy_runs, ref, horizon)
        jit_compile = None
        if jit:
            simj = gearlib_simulator(jit=True)
            comp_s, gj = timed(run_gearlib, simj, name, t_end)
            jit_compile = simj.stats["build_s"]
            rec.add(case, "jit_compile_s", jit_compile, "s",
                    note=f"gcc compile + build of the {simj.stats['integrators_built']} IDAS "
                         f"integrators of this scenario (first run {comp_s:.2f} s in all)", n=1)
            agreement(rec, name, gj, scipy_runs, None, horizon, label="gearlib_jit")
        # interleaved repetitions: every ratio from runs made side by side
        W = {"gearlib": [], "gearlib_jit": [], "Radau": [], "BDF": []}
        for k in range(reps):
            W["gearlib"].append(timed(run_gearlib, sim, name, t_end)[0])
            if jit:
                W["gearlib_jit"].append(timed(run_gearlib, simj, name, t_end)[0])
            for method in scipy_runs:
                W[method].append(timed(run_scipy, gb, name, method)[0])
            log(f"[chariot] {name} rep {k + 1}/{reps}: " + ", ".join(
                f"{a} {v[-1]:.3f} s" for a, v in W.items() if v))
        _timing_records(rec, case, W, horizon, agree, reps)
        # one instrumented run: IDAS work and the IDAS / Python split of the wall time
        for label, s in (("", sim), ("_jit", simj)):
            if s is None:
                continue
            with idas_counters(s) as acc:
                wall, _ = timed(run_gearlib, s, name, t_end)
            _profile_records(rec, case, label, wall, acc)
    return rec


def _ratios(num, den):
    return [a / b for a, b in zip(num, den, strict=True) if a and b]


def _timing_records(rec, case, W, horizon, agree, reps):
    g, gj = W["gearlib"], W["gearlib_jit"]
    rec.add(case, "wall_s", None, "s", samples=g, note="warm: model built, integrators cached")
    rec.add(case, "realtime_factor", None, "1", samples=[horizon / w for w in g],
            target=">= 100", met=median([horizon / w for w in g]) >= 100,
            note=f"simulated {horizon:g} s / wall")
    if gj:
        rec.add(case, "wall_jit_s", None, "s", samples=gj,
                note="warm, compiled integrators (jit=True, gcc -O2 -ffp-contract=off)")
        rec.add(case, "realtime_factor_jit", None, "1", samples=[horizon / w for w in gj],
                target=">= 100", met=median([horizon / w for w in gj]) >= 100)
        rec.add(case, "jit_speedup", None, "1", samples=_ratios(g, gj),
                note="wall without JIT / wall with JIT, per repetition")
    for method in ("Radau", "BDF"):
        if not W[method]:
            continue
        m = method.lower()
        rec.add(case, f"scipy_{m}_wall_s", None, "s", samples=W[method],
                note="solve_ivp, rtol 1e-7, Gearbox built (modes cached), analytic Jacobian")
        for label, gl in (("", g), ("_jit", gj)):
            if not gl:
                continue
            if agree.get(method):
                rec.add(case, f"speedup{label}_vs_scipy_{m}", None, "1",
                        samples=_ratios(W[method], gl), note="SciPy wall / gearlib wall, per repetition")
            else:
                rec.add(case, f"speedup{label}_vs_scipy_{m}", None, "1",
                        note="not compared: the runs disagree on the physics (see *_agree)")
    if W["Radau"] and W["BDF"]:
        best = [min(a, b) for a, b in zip(W["Radau"], W["BDF"], strict=True)]
        both = agree.get("Radau") and agree.get("BDF")
        for label, gl in (("", g), ("_jit", gj)):
            if not gl:
                continue
            if both:
                r = _ratios(best, gl)
                rec.add(case, f"speedup{label}_vs_best_scipy", None, "1", samples=r,
                        target=">= 30", met=median(r) >= 30,
                        note="faster of Radau/BDF in each repetition / gearlib")
            else:
                rec.add(case, f"speedup{label}_vs_best_scipy", None, "1", target=">= 30", met=False,
                        note="not compared: a SciPy run disagrees on the physics")


def _profile_records(rec, case, label, wall, acc):
    steps = acc["nsteps"]
    idas = acc["integrate_s"]
    rec.add(case, f"idas_steps{label}", int(steps), "1",
            note=f"{int(acc['nsteps_grid1'])} of them in event location (1-sample calls); "
                 f"{int(acc['calls'])} integrator calls, {int(acc['netfails'])} error-test and "
                 f"{int(acc['nncfails'])} Newton failures")
    rec.add(case, f"idas_residual_evals{label}", int(acc["nfevals"]), "1")
    rec.add(case, f"idas_jacobian_evals{label}", int(acc["nlinsetups"]), "1")
    rec.add(case, f"profiled_wall{label}_s", wall, "s", n=1, note="one instrumented warm run")
    rec.add(case, f"idas_share{label}", idas / wall if wall else None, "1",
            note=f"{idas:.3f} s inside the IDAS calls (residual {acc['t_wall_daeF']:.3f} s, "
                 f"Jacobian {acc['t_wall_jacF']:.3f} s), {wall - idas:.3f} s Python (events, "
                 f"mode switches, steady start, outputs)")
    rec.add(case, f"idas_us_per_step{label}", 1e6 * idas / steps if steps else None, "us")


# ---- time to first result, in a fresh process --------------------------------------------------
def first_result(rec, reps=3, jit=True, t_end=None, scenarios=SCENARIOS, log=print):
    """Fresh processes: on CasADi's virtual machine (what ``jit='auto'`` does with a cold
    cache), and with ``jit=True`` from a cold cache (compiled in the process) and a warm one
    (loaded: ``jit='auto'`` and ``'on'`` alike once the cache holds the modes)."""
    import shutil
    import tempfile
    script = os.path.join(HERE, "first_result.py")
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cache = tempfile.mkdtemp(prefix="gearlib_jit_")
    variants = [("", False, None)] + ([("_jit_cold", True, "cold"), ("_jit_warm", True, "warm")]
                                      if jit else [])
    try:
        for name in scenarios:
            case = f"chariot_{name}"
            for sfx, flag, state in variants:
                cmd = [sys.executable, script, name] + (["--jit"] if flag else []) + \
                      (["--t-end", str(t_end)] if t_end else [])
                if state == "warm":  # one untimed process fills the cache
                    _fresh(cmd, dict(env, GEARLIB_CACHE_DIR=cache))
                out, proc = [], []
                for k in range(reps):
                    d = tempfile.mkdtemp(prefix="gearlib_jit_") if state == "cold" else cache
                    o, wall = _fresh(cmd, dict(env, GEARLIB_CACHE_DIR=d))
                    if state == "cold":
                        shutil.rmtree(d, ignore_errors=True)
                    out.append(o)
                    proc.append(wall)
                    log(f"[ttfr] {name}{sfx} rep {k + 1}/{reps}: {o['first_result']:.2f} s "
                        f"(process {wall:.2f} s)")
                _ttfr_records(rec, case, sfx, out, proc)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    return rec


#: time to first result targets: on the virtual machine (a cold cache) and from a warm cache
TTFR_TARGET = {"": 2.0, "_jit_warm": 0.5}


def _fresh(cmd, env):
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1]), wall


def _ttfr_records(rec, case, sfx, out, proc):
    fr = [o["first_result"] for o in out]
    goal = TTFR_TARGET.get(sfx)
    extra = {"target": f"<= {goal:g} s", "met": median(fr) <= goal} if goal else {}
    rec.add(case, f"ttfr{sfx}_s", None, "s", samples=fr,
            note="fresh process: model.build + Simulator + steady start + first run "
                 "(interpreter start and imports excluded)", **extra)
    rec.add(case, f"ttfr{sfx}_process_s", None, "s", samples=proc,
            note="whole process: interpreter start, imports, build, first run")
    rec.add(case, f"ttfr{sfx}_import_s", None, "s", samples=[o["import"] for o in out])
    rec.add(case, f"ttfr{sfx}_build_s", None, "s", samples=[o["build"] for o in out],
            note="components, flattening, mode-independent reduction")
    rec.add(case, f"ttfr{sfx}_first_run_s", None, "s", samples=[o["first_run"] for o in out],
            note="steady start, per-mode reduction and integrators, the run, outputs")
    rec.add(case, f"ttfr{sfx}_integrator_build_s", None, "s",
            samples=[o["integrator_build_s"] for o in out],
            note="building (compiling or loading) the integrators")

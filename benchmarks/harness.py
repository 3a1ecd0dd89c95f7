"""Measurement helpers of the benchmark suite: records, medians with spreads, IDAS counters.

A result is a list of records ``{"case", "metric", "value", "unit"}``; a record that is the
median of repetitions also has ``"n"`` (repetitions) and ``"spread"`` (``[min, max]`` of the
repetitions). Optional fields: ``"note"`` (what was measured, why a value is missing),
``"target"`` (the issue's target as text) and ``"met"`` (true/false).
"""
from __future__ import annotations

import contextlib
import json
import math
import statistics
import sys
import time
from collections import Counter

import numpy as np


def simulate_module():
    """``gearlib.simulate`` as a module (``gearlib.simulate`` the attribute is the function)."""
    import gearlib.simulate  # noqa: F401
    return sys.modules["gearlib.simulate"]


class Records:
    """Collects the records of one benchmark run."""

    def __init__(self):
        self.items = []

    def add(self, case, metric, value, unit, *, samples=None, note=None, target=None, met=None,
            **extra):
        """Add a value, or the median of ``samples`` (then ``value`` is ignored)."""
        rec = {"case": case, "metric": metric}
        if samples is not None:
            vals = [float(v) for v in samples if v is not None and math.isfinite(v)]
            if vals:
                rec["value"] = float(statistics.median(vals))
                rec["spread"] = [float(min(vals)), float(max(vals))]
            else:
                rec["value"] = None
                rec["spread"] = None
            rec["n"] = len(vals)
        else:
            rec["value"] = _plain(value)
        rec["unit"] = unit
        if note:
            rec["note"] = note
        if target is not None:
            rec["target"] = target
            rec["met"] = met
        rec.update({k: _plain(v) for k, v in extra.items()})
        self.items.append(rec)
        return rec

    def get(self, case, metric):
        for r in self.items:
            if r["case"] == case and r["metric"] == metric:
                return r
        return None

    def value(self, case, metric, default=None):
        r = self.get(case, metric)
        return default if r is None or r["value"] is None else r["value"]

    def write(self, path):
        with open(path, "w") as fh:
            json.dump(self.items, fh, indent=1)
            fh.write("\n")

    def markdown(self):
        rows = ["| case | metric | value | spread (min-max) | n | unit | target | note |",
                "|---|---|---|---|---|---|---|---|"]
        for r in self.items:
            sp = r.get("spread")
            spread = f"{fmt(sp[0])} - {fmt(sp[1])}" if sp else ""
            tgt = ""
            if "target" in r:
                tgt = f"{r['target']} ({'met' if r['met'] else 'MISSED'})" if r["met"] is not None \
                    else r["target"]
            rows.append(f"| {r['case']} | {r['metric']} | {fmt(r['value'])} | {spread} | "
                        f"{r.get('n', '')} | {r['unit']} | {tgt} | {r.get('note', '')} |")
        return "\n".join(rows)


def _plain(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def fmt(v):
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v == 0:
            return "0"
        a = abs(v)
        if a >= 1e5 or a < 1e-3:
            return f"{v:.3g}"
        if a >= 100:
            return f"{v:.0f}"
        if a >= 10:
            return f"{v:.1f}"
        return f"{v:.3g}"
    return str(v)


def timed(fn, *args, **kw):
    """(seconds, result) of one call."""
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return time.perf_counter() - t0, out


def median(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return float(statistics.median(xs)) if xs else float("nan")


def fit_exponent(ns, ts):
    """Least-squares slope of log t against log n (the growth exponent) and its fit residual."""
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = (ns > 0) & (ts > 0) & np.isfinite(ts)
    if ok.sum() < 2:
        return float("nan"), float("nan")
    x, y = np.log(ns[ok]), np.log(ts[ok])
    A = np.vstack([x, np.ones_like(x)]).T
    coef, res, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = float(np.sqrt(np.mean((A @ coef - y) ** 2)))
    return float(coef[0]), resid


# ---- IDAS counters ---------------------------------------------------------------------------
STAT_KEYS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails")
TIME_KEYS = ("t_wall_daeF", "t_wall_jacF")


@contextlib.contextmanager
def idas_counters(sim):
    """Count IDAS work while the block runs: wraps ``_Run.integrate`` of gearlib's simulator and
    reads the statistics of the integrator's bound buffer after each call (the buffer
    evaluation of :class:`gearlib.fastcall.FastFunction` keeps them; the cumulative time
    counters are differenced per call). Yields a Counter with ``integrate_s`` (wall time inside
    the integrator calls, i.e. IDAS including the CasADi residual and Jacobian evaluations),
    ``calls``, the IDAS counters of :data:`STAT_KEYS` and ``t_wall_daeF``/``t_wall_jacF``
    (residual and Jacobian evaluation time inside IDAS)."""
    S = simulate_module()
    acc = Counter()
    last = {}
    for key, ff in sim._outmaps.items():  # cumulative time counters so far
        if key[1] == "integrator":
            try:
                st = ff.buf.stats()
            except RuntimeError:
                continue
            for k in TIME_KEYS:
                last[(key[0], key[2], key[3], k)] = st.get(k, 0.0)
    orig = S._Run.integrate

    def integrate(run, dae, t, H, X0, z, c, ts, grid=None, **kw):
        if run.sim is not sim:
            return orig(run, dae, t, H, X0, z, c, ts, grid, **kw)
        g = run.sim.grid if grid is None else grid
        t0 = time.perf_counter()
        try:
            return orig(run, dae, t, H, X0, z, c, ts, grid, **kw)
        finally:
            acc["integrate_s"] += time.perf_counter() - t0
            acc["calls"] += 1
            ms = kw.get("max_steps")
            ff = run.sim._outmaps.get((dae.combo, "integrator", g, ms))
            if ff is not None:
                try:
                    st = ff.buf.stats()
                except RuntimeError:
                    st = None
                if st:
                    for k in STAT_KEYS:
                        acc[k] += st.get(k, 0)
                    acc[f"nsteps_grid{g}"] += st.get("nsteps", 0)
                    for k in TIME_KEYS:
                        key = (dae.combo, g, ms, k)
                        v = st.get(k, 0.0)
                        acc[k] += v - last.get(key, 0.0)
                        last[key] = v

    S._Run.integrate = integrate
    try:
        yield acc
    finally:
        S._Run.integrate = orig

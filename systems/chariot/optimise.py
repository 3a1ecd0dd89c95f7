"""Shift-schedule optimisation of the Chariot gearbox.

Each clutch voltage is a piecewise-linear profile of ``K`` knots (times and values are model
parameters, ``v_low.times[i]``, ``v_low.values[i]``, ...). The first and last values are fixed
(the off-going clutch goes from 24 V to 0 V, the on-coming one from 0 V to 24 V: the shift must
end in the other gear); the knot times and the inner values are the decision variables, with
``t_{i+1} - t_i >= 0.02 s`` and ``0 <= V <= 24 V``.

Objectives (all over the whole run):

- ``smoothness``: ``integral (T_out - T_L)^2 dt`` [N^2 m^2 s], the output shaft torque against
  the load: a smooth shift keeps the output torque at the load torque;
- ``energy``: ``integral (tau w_rel) dt`` over both clutches [J], the heat in the clutch packs;
- ``duration``: the time the on-coming clutch locks [s].

Constraints: the on-coming clutch locks by ``deadline`` (unless the objective is the duration),
the motor current stays below its 8 A rating (peak over the run). Gradients are exact forward
sensitivities through every mode switch (:mod:`gearlib.sensitivity`).
"""
from __future__ import annotations

import json
import os

import numpy as np

from gearlib.errors import GearlibError
from gearlib.optimise import minimize
from gearlib.sensitivity import Sensitivity, event_time, integral, maximum
from gearlib.simulate import Simulator
from gearlib.steady import steady_state_jacobian

from . import model, scenarios
from .parameters import chariot_parameters

I_RATED = 8.0  # A, motor rating (paper: "each one draws up to 8 A")
MIN_GAP = 0.02  # s, between knots
ONCOMING = {"upshift": ("clutch_high", "low"), "downshift": ("clutch_low", "high")}


def initial_schedule(name, knots=3, p=None, start=None, duration=None):
    """The paper's 1-s cross-ramp at ``t_shift`` as ``knots``-point profiles."""
    p = p or chariot_parameters()
    t0 = p["t_shift"] if start is None else start
    T = p["t_ramp"] if duration is None else duration
    times = list(np.linspace(t0, t0 + T, knots))
    V = p["V_cmax"]
    down = list(np.linspace(V, 0.0, knots))
    up = list(np.linspace(0.0, V, knots))
    off, on = ("low", "high") if name == "upshift" else ("high", "low")
    return {off: (times, down), on: (list(times), up)}


class ScheduleProblem:
    """Decision vector <-> schedule knots, and the evaluation of objective and constraints."""

    def __init__(self, name, objective, schedule, deadline=None, rtol=1e-8, sets=None):
        if name not in ONCOMING:
            raise GearlibError(f"no Chariot scenario {name!r}")
        if objective not in ("smoothness", "energy", "duration"):
            raise GearlibError(f"unknown objective {objective!r}; choose smoothness, energy or "
                               f"duration")
        self.name, self.objective, self.deadline = name, objective, deadline
        self.sets = dict(sets or {})
        self.K = len(schedule["low"][0])
        self.sim = Simulator(model.build(schedule=schedule), rtol=rtol, atol=rtol * 1e-2)
        self.p = chariot_parameters({k: v for k, v in self.sets.items() if k not in self._knot_names()})
        self.t_end = self.p["t_end"]
        # decision variables: all knot times, inner knot values
        self.names = []
        for side in ("low", "high"):
            self.names += [f"v_{side}.times[{i}]" for i in range(self.K)]
            self.names += [f"v_{side}.values[{i}]" for i in range(1, self.K - 1)]
        self.x0 = self.vector(schedule)

    def _knot_names(self):
        return {f"v_{s}.{k}[{i}]" for s in ("low", "high") for k in ("times", "values")
                for i in range(self.K)}

    def vector(self, schedule):
        x = []
        for side in ("low", "high"):
            t, v = schedule[side]
            x += list(t) + list(v[1:-1])
        return np.array(x, float)

    def schedule(self, x, base):
        out, k = {}, 0
        for side in ("low", "high"):
            t = list(x[k:k + self.K])
            k += self.K
            v = list(base[side][1])
            v[1:-1] = list(x[k:k + self.K - 2])
            k += self.K - 2
            out[side] = (t, v)
        return out

    def bounds(self):
        lb, ub = [], []
        for _side in ("low", "high"):
            lb += [1.0] * self.K
            ub += [self.t_end - 1.0] * self.K
            lb += [0.0] * (self.K - 2)
            ub += [self.p["V_cmax"]] * (self.K - 2)
        return np.array(lb), np.array(ub)

    def functionals(self):
        on, _ = ONCOMING[self.name]
        f = {"lock": event_time(on, 0, 0.0, self.t_end, label="lock"),
             "current": maximum("motor_current_A", 0.0, self.t_end, label="current")}
        if self.objective == "smoothness":
            f["objective"] = integral("torque_error_sq", 0.0, self.t_end, label="objective")
        elif self.objective == "energy":
            f["objective"] = integral("clutch_power_W", 0.0, self.t_end, label="objective")
        return f

    def run(self, x, tangents=True):
        """Values and derivatives of the functionals at decision vector ``x``."""
        params = dict(zip(self.names, x, strict=True))
        res = scenarios.run(self.name, self.sim, {**self.sets, **params}, tape=True)
        smode, ss, pv = res.start
        J0 = steady_state_jacobian(self.sim, smode, 0.0, ss, pv, self.names)
        funcs = self.functionals()
        sens = Sensitivity(self.sim, res, list(funcs.values()), self.names,
                           signals=scenarios.bind_signals(self.sim), x0_jacobian=J0)
        # forward mode: through the Stribeck transients its tangents are the more accurate
        # (the adjoint's backward IDAS solve does not take the short steps there)
        r = sens.run("forward" if tangents else "values")
        return res, {k: r[fi.name] for k, fi in funcs.items()}

    def constraints(self, x):
        """Knot ordering (linear), lock by the deadline, peak current <= 8 A."""
        rows, lbg, ubg = [], [], []
        k = 0
        for _side in ("low", "high"):
            for i in range(self.K - 1):
                row = np.zeros(len(x))
                row[k + i + 1], row[k + i] = 1.0, -1.0
                rows.append(row)
                lbg.append(MIN_GAP)
                ubg.append(np.inf)
            k += self.K + self.K - 2
        return np.array(rows), lbg, ubg

    def evaluate(self, x, gradients=True):
        _, r = self.run(x, tangents=gradients)
        n = len(x)
        grad = (lambda key: np.array([r[key]["d"][w] for w in self.names])) if gradients else \
            (lambda key: np.zeros(n))  # noqa: E731
        if self.objective == "duration":
            f, df = r["lock"]["value"], grad("lock")
        else:
            f, df = r["objective"]["value"], grad("objective")
        A, _, _ = self.constraints(x)
        g = list(A @ x)
        dg = list(A)
        if self.objective != "duration" and self.deadline is not None:
            g.append(r["lock"]["value"])
            dg.append(grad("lock"))
        g.append(r["current"]["value"])
        dg.append(grad("current"))
        return f, np.array(g), df, np.array(dg).reshape(len(g), n)

    def constraint_bounds(self):
        _, lbg, ubg = self.constraints(self.x0)
        if self.objective != "duration" and self.deadline is not None:
            lbg.append(-np.inf)
            ubg.append(self.deadline)
        lbg.append(-np.inf)
        ubg.append(I_RATED)
        return lbg, ubg


def optimise(name, objective, deadline=None, knots=3, max_iter=30, sets=None, out=None,
             schedule=None, log=print, rtol=1e-8):
    """Optimise the clutch schedule of scenario ``name``; writes ``optimal_profile.json`` and a
    before/after figure to ``out`` when given. Returns a summary dict."""
    from gearlib.settings import parse_sets
    if isinstance(sets, list):
        sets = parse_sets(sets, None) if sets else {}
    base = schedule or initial_schedule(name, knots)
    prob = ScheduleProblem(name, objective, base, deadline, rtol=rtol, sets=sets)
    lbx, ubx = prob.bounds()
    lbg, ubg = prob.constraint_bounds()
    res = minimize(prob.evaluate, prob.x0, lbx, ubx, lbg, ubg, max_iter=max_iter, log=log)
    best = prob.schedule(res.x, base)
    summary = {
        "system": "chariot", "scenario": name, "objective": objective, "deadline": deadline,
        "knots": {side: {"times": [float(t) for t in best[side][0]],
                         "values": [float(v) for v in best[side][1]]} for side in ("low", "high")},
        "initial_knots": {side: {"times": [float(t) for t in base[side][0]],
                                 "values": [float(v) for v in base[side][1]]} for side in ("low", "high")},
        "objective_before": res.f0, "objective_after": res.f,
        "constraints": _constraint_report(prob, res),
        "iterations": res.iterations, "evaluations": res.evaluations, "status": res.status,
        "success": res.success, "wall_s": res.wall_s,
    }
    summary.update(_verdict(prob, res, summary["constraints"]))
    paths = {}
    if out:
        os.makedirs(out, exist_ok=True)
        paths["profile"] = os.path.join(out, "optimal_profile.json")
        with open(paths["profile"], "w") as fh:
            json.dump(summary, fh, indent=1)
        paths["png"] = _figure(prob, base, best, os.path.join(out, "optimal_profile.png"), summary)
    summary["paths"] = paths
    return summary


UNITS = {"smoothness": "N2.m2.s", "energy": "J", "duration": "s"}


def _verdict(prob, res, constraints):
    """The objective's unit; whether IPOPT converged and the schedule returned is feasible, and
    why not."""
    broken = [c for c in constraints if c["after"] > c["upper"] + 1e-6 * max(1.0, abs(c["upper"]))]
    why = []
    if not res.success:
        why.append(f"IPOPT did not converge ({res.status})")
    for c in broken:
        why.append(f"{c['name']}: {c['after']:.6g} > {c['upper']:.6g}"
                   + (" (the deadline cannot be met with this schedule: give a later --deadline)"
                      if "deadline" in c["name"] else ""))
    return {"objective_unit": UNITS[prob.objective], "converged": bool(res.success),
            "feasible": not broken, "why": "; ".join(why) or "converged and feasible"}


def _constraint_report(prob, res):
    names = ["knot gap"] * (2 * (prob.K - 1))
    if prob.objective != "duration" and prob.deadline is not None:
        names.append("lock time [s] <= deadline")
    names.append("peak motor current [A] <= 8")
    lbg, ubg = prob.constraint_bounds()
    out = []
    for i, n in enumerate(names):
        if n == "knot gap":
            continue
        out.append({"name": n, "before": float(res.g0[i]), "after": float(res.g[i]),
                    "upper": float(ubg[i])})
    return out


def load_profile(path):
    """Schedule {"low": (times, values), "high": (...)} from an optimal_profile.json."""
    try:
        with open(path) as fh:
            doc = json.load(fh)
        return {s: (doc["knots"][s]["times"], doc["knots"][s]["values"]) for s in ("low", "high")}
    except (OSError, KeyError, ValueError) as exc:
        raise GearlibError(f"cannot read the profile {path!r}: {exc}") from None


def _figure(prob, before, after, path, summary):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    runs = []
    for sched in (before, after):
        sim = Simulator(model.build(schedule=sched), rtol=1e-7, atol=1e-9)
        runs.append(scenarios.run(prob.name, sim, prob.sets))
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    panels = [("v_clutch_low_V", "low clutch [V]"), ("v_clutch_high_V", "high clutch [V]"),
              ("output_speed_rpm", "output speed [rpm]"), ("output_torque_lbin", "output torque [lb-in]")]
    for ax, (sig, lab) in zip(axes.ravel(), panels, strict=True):
        for res, style, label in zip(runs, ("--", "-"), ("before", "after"), strict=True):
            ax.plot(res.time, res[sig], style, lw=1.0, label=label)
        ax.set_ylabel(lab, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"Chariot {prob.name}: {prob.objective} {summary['objective_before']:.4g} -> "
                 f"{summary['objective_after']:.4g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

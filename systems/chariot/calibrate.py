"""Least-squares calibration of the Chariot model to the shift timings the paper reports.

The paper gives four timings in its text (Figs. 9 and 10): the upshift output "started to
respond" at about 3.8 s and "settled to a steady value" at about 5.5 s; the downshift output
responded at about 3.3 s and "quickly settled" at about 3.8 s. Each is a metric of
:mod:`gearlib.systems.chariot.metrics`; on a simulated run the metric is the time a band edge is
crossed, so it is a crossing functional whose exact derivative with respect to any parameter
comes from :mod:`gearlib.sensitivity` (through every lock and unlock before it).

The fit minimises ``sum ((m_i(p) - target_i) / sigma_i)^2`` over the logarithms of the chosen
parameters (they are positive) by Levenberg-Marquardt with that exact Jacobian. ``sigma_i`` is
the reading uncertainty of an "about x s" in the text (assumed 0.1 s: the figures' time axes are
read to a tenth of a second). The Jacobian-based covariance ``(J^T J)^-1`` of the weighted
residuals gives the parameter uncertainty; with fewer residuals than parameters, or a
rank-deficient Jacobian, the unidentifiable directions are reported instead.

``python -m gearlib.systems.chariot.calibrate [--params h_eff,kp,kI] [--json FILE]``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass

import numpy as np

from gearlib.errors import GearlibError
from gearlib.sensitivity import Sensitivity, crossing
from gearlib.simulate import Simulator
from gearlib.steady import steady_state_jacobian

from . import metrics, model, scenarios
from .parameters import chariot_parameters

SIGMA_S = 0.1  # s, assumed reading uncertainty of the paper's "about x s"


@dataclass(frozen=True)
class Target:
    scenario: str
    metric: str
    value: float  # s
    source: str
    sigma: float = SIGMA_S


#: The paper's timings (metric definitions: ``metrics.METRICS``). The upshift's "started to
#: respond" is read as the rise towards high gear, not the tie-up dip before it (see
#: docs/validation.md).
PAPER_TARGETS = (
    Target("upshift", "output_moves_to_new_gear_s", 3.8, "text on Fig. 9: 'started to respond' ~3.8 s"),
    Target("upshift", "output_settles_s", 5.5, "text on Fig. 9: 'settled to a steady value' ~5.5 s"),
    Target("downshift", "output_responds_s", 3.3, "text on Fig. 10: output responds ~3.3 s"),
    Target("downshift", "output_settles_s", 3.8, "text on Fig. 10: 'quickly settled' ~3.8 s"),
)

#: parameter -> (plausible range, why): a fit outside it is reported as implausible
PLAUSIBLE = {
    # the clutch force goes as 1/h_eff^2 at the saturated coil current, and the nominal h_eff
    # makes the static capacity equal to the 70 lb-ft rating of Table IV
    "h_eff": ((0.444e-3, 0.888e-3), "static clutch capacity 0.5-2x the 70 lb-ft rating (Table IV), "
              "force ~ 1/h_eff^2"),
    "kp": ((0.0095, 0.95), "within 10x of Table II's 0.01 V/rpm"),
    "kI": ((0.095, 9.5), "within 10x of Table II's 0.1 V/(rpm s)"),
    "kd": ((0.00095, 0.095), "within 10x of Table II's 0.001 V s/rpm"),
    "mu_k": ((0.03, 0.15), "wet/dry clutch facings, 0.03-0.15"),
    "xi_s": ((1e-6, 1e-3), "structural damping ratio of steel shafts at their modes"),
}

T_SHIFT_KEY = "t_shift"
CROSSING_METRICS = ("output_responds_s", "output_moves_to_new_gear_s", "output_within_10pct_s",
                    "output_settles_s")


def _speeds(p, scenario):
    """(start, target) kinematic output speed [rpm] of a shift at the set point."""
    rpm = p["Omega_set"] * 60.0 / (2.0 * math.pi)
    low, high = p["n12"] * p["n34"] * p["n56"] * rpm, p["n12"] * rpm
    return (low, high) if scenario == "upshift" else (high, low)


def _edge(res, levels, a, b, which, value):
    """The band edge whose first/last crossing on [a, b] is the metric ``value``."""
    t, y = res.time, res["output_speed_rpm"]
    best = None
    for lv in levels:
        sel = (t >= a) & (t <= b)
        d = y[sel] - lv
        k = np.nonzero(np.sign(d[1:]) * np.sign(d[:-1]) < 0)[0]
        if not len(k):
            continue
        i = int(k[0] if which == "first" else k[-1])
        ts = t[sel]
        tc = ts[i] + (ts[i + 1] - ts[i]) * d[i] / (d[i] - d[i + 1]) if d[i] != d[i + 1] else ts[i + 1]
        if best is None or abs(tc - value) < abs(best[1] - value):
            best = (lv, tc)
    if best is None or abs(best[1] - value) > 1e-3:
        return None
    return best[0]


def metric_functional(res, target, p):
    """The crossing functional that equals ``target.metric`` on the run ``res`` (the metric is
    piecewise smooth in the parameters: which band edge defines it can change between runs)."""
    t_shift, t_end = p[T_SHIFT_KEY], float(res.time[-1])
    w_start, w_target = _speeds(p, target.scenario)
    m = metrics.shift_metrics(res, target.scenario, t_shift, w_target,
                              p["Omega_set"] * 60.0 / (2.0 * math.pi))[target.metric]
    if m is None:
        raise GearlibError(f"calibration: {target.scenario} metric {target.metric} does not occur "
                           f"in the run")
    up = 1 if target.scenario == "upshift" else -1
    if target.metric == "output_moves_to_new_gear_s":
        levels, which = [w_start * (1 + 0.01 * up)], "first"
    elif target.metric == "output_responds_s":
        levels, which = [w_start * 1.01, w_start * 0.99], "first"
    elif target.metric in ("output_settles_s", "output_within_10pct_s"):
        band = 0.02 if target.metric == "output_settles_s" else 0.10
        levels, which = [w_target * (1 + band), w_target * (1 - band)], "last"
    else:
        raise GearlibError(f"calibration: metric {target.metric!r} is not a crossing time; "
                           f"choose one of {', '.join(CROSSING_METRICS)}")
    lv = _edge(res, levels, t_shift, t_end, which, m)
    if lv is None:
        raise GearlibError(f"calibration: no band-edge crossing reproduces {target.metric} = {m:.4f} s")
    return crossing("output_speed_rpm", lv, t_shift, t_end, which=which,
                    label=f"{target.scenario}.{target.metric}"), m


class Calibration:
    """The metrics of the targets and their exact Jacobian at a parameter point."""

    def __init__(self, targets=PAPER_TARGETS, params=("h_eff", "kp", "kI"), sets=None, rtol=1e-8):
        self.targets = tuple(targets)
        for t in self.targets:
            if t.metric not in CROSSING_METRICS:
                raise GearlibError(f"calibration: metric {t.metric!r} is not a crossing time; "
                                   f"choose one of {', '.join(CROSSING_METRICS)}")
            if t.scenario not in ("upshift", "downshift"):
                raise GearlibError(f"calibration: no Chariot scenario {t.scenario!r}")
        self.params = list(params)
        self.sets = dict(sets or {})
        self.rtol = rtol
        self.scenarios = sorted({tg.scenario for tg in self.targets})
        self.sims = {s: Simulator(model.build(), rtol=rtol, atol=rtol * 1e-2) for s in self.scenarios}
        free = [e[0] for e in self.sims[self.scenarios[0]].flat.free]
        for n in self.params:
            why = scenarios.fixed_reason(n)
            if n not in free or why:
                from gearlib.errors import did_you_mean
                raise GearlibError(f"calibration: {n!r} " + (
                    f"cannot be fitted: {why}" if why else "is not a parameter of the Chariot "
                    "model" + did_you_mean(n, free) + " ('gearlib params chariot' lists them)"))
        if not self.params:
            raise GearlibError("calibration: name at least one parameter to fit")
        self.p0 = chariot_parameters(self.sets)
        self.evaluations = 0

    def nominal(self):
        return np.array([self.p0[n] for n in self.params])

    def evaluate(self, values, jacobian=True):
        """(metric values [s], d metric / d parameter) at parameter ``values``; without
        ``jacobian`` the derivatives are zeros, and :meth:`jacobian` computes them later from
        the same recorded runs (a rejected trial step costs only the plain runs)."""
        sets = {**self.sets, **dict(zip(self.params, map(float, values), strict=True))}
        p = chariot_parameters(sets)
        m = np.zeros(len(self.targets))
        self.sampled = np.zeros(len(self.targets))  # the metrics on the 1-ms samples
        self.evaluations += 1
        self._last = []
        for s in self.scenarios:
            sim = self.sims[s]
            res = scenarios.run(s, sim, sets, tape=True)
            rows = [i for i, tg in enumerate(self.targets) if tg.scenario == s]
            funcs = []
            for i in rows:
                f, self.sampled[i] = metric_functional(res, self.targets[i], p)
                funcs.append(f)
            r = Sensitivity(sim, res, funcs, self.params,
                            signals=scenarios.bind_signals(sim)).run("values")
            for i, f in zip(rows, funcs, strict=True):
                m[i] = r[f.name]["value"]  # the crossing located on the dense output
            self._last.append((sim, res, rows, funcs))
        return m, (self.jacobian() if jacobian else np.zeros((len(m), len(self.params))))

    def jacobian(self):
        """d metric / d parameter of the last :meth:`evaluate` (forward sensitivities, with the
        steady start's dependence on the parameters)."""
        J = np.zeros((len(self.targets), len(self.params)))
        for sim, res, rows, funcs in self._last:
            smode, ss, pv = res.start
            J0 = steady_state_jacobian(sim, smode, 0.0, ss, pv, self.params)
            r = Sensitivity(sim, res, funcs, self.params, signals=scenarios.bind_signals(sim),
                            x0_jacobian=J0).run("forward")
            for i, f in zip(rows, funcs, strict=True):
                J[i] = [r[f.name]["d"][n] for n in self.params]
        return J


def fit(cal, start=None, max_iter=20, xtol=1e-7, log=print):
    """Levenberg-Marquardt in log-parameters, stopped when the next step would change every
    parameter by less than ``xtol`` (relative) or no damped step reduces the residual. Returns
    a dict with the fitted values, residuals, covariance-based standard deviations,
    correlations and plausibility flags."""
    tg = np.array([t.value for t in cal.targets])
    sig = np.array([t.sigma for t in cal.targets])
    p = np.array(cal.nominal() if start is None else start, float)
    if np.any(p <= 0):
        raise GearlibError("calibration: parameters are fitted in logarithms and must be positive")
    th = np.log(p)
    m, J = cal.evaluate(p)
    r = (m - tg) / sig
    A = J * p / sig[:, None]  # d r / d log p
    lam = 1e-3
    history = [(0, float(r @ r))]
    m_start = m.copy()
    it, status = 0, "maximum iterations"
    for it in range(1, max_iter + 1):
        g, H = A.T @ r, A.T @ A
        accepted = False
        for _ in range(8):
            step = -np.linalg.solve(H + lam * np.diag(np.maximum(np.diag(H), 1e-12)), g)
            step = np.clip(step, -0.7, 0.7)  # at most a factor 2 per iteration
            if np.max(np.abs(step)) < xtol:
                break
            pn = np.exp(th + step)
            try:
                mn, _ = cal.evaluate(pn, jacobian=False)
            except GearlibError as exc:
                if log:
                    log(f"  step rejected ({exc}); more damping")
                lam *= 10
                continue
            rn = (mn - tg) / sig
            if rn @ rn < r @ r:
                th, p, m, r = th + step, pn, mn, rn
                J = cal.jacobian()
                A = J * p / sig[:, None]
                lam = max(lam / 10, 1e-9)
                accepted = True
                break
            lam *= 10
        if not accepted:
            status = "converged" if np.max(np.abs(step)) < xtol else "no damped step reduces the residual"
            break
        history.append((it, float(r @ r)))
        if log:
            log(f"iteration {it}: sum of squared weighted residuals {r @ r:.6g}, "
                + ", ".join(f"{n} = {v:.5g}" for n, v in zip(cal.params, p, strict=True)))
    rep = _report(cal, p, m, J, r, A, tg, sig, m_start, it, history)
    rep["status"] = status
    return rep


def _report(cal, p, m, J, r, A, tg, sig, m_start, iterations, history):
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    n = len(p)
    rank = int(np.sum(s > 1e-8 * s[0])) if len(s) else 0
    dof = len(r) - n
    out = {"parameters": {}, "targets": [], "iterations": iterations, "evaluations": cal.evaluations,
           "chi2": float(r @ r), "dof": dof, "rank": rank, "history": history,
           "singular_values": [float(v) for v in s]}
    if rank == n:
        cov = Vt.T @ np.diag(1.0 / s ** 2) @ Vt  # of log p
        std = np.sqrt(np.diag(cov))
        corr = cov / np.outer(std, std)
        out["correlation"] = corr.tolist()
    else:
        std = np.full(n, np.inf)
        out["unidentified_directions"] = [dict(zip(cal.params, map(float, v), strict=True))
                                          for v in Vt[rank:]]
    for i, name in enumerate(cal.params):
        (lo, hi), why = PLAUSIBLE.get(name, ((0.0, math.inf), "no range given"))
        out["parameters"][name] = {
            "nominal": float(cal.p0[name]), "fitted": float(p[i]), "ratio": float(p[i] / cal.p0[name]),
            "rel_std": float(std[i]) if np.isfinite(std[i]) else None,
            "plausible": bool(lo <= p[i] <= hi), "plausible_range": [lo, hi], "why": why}
    for i, t in enumerate(cal.targets):
        out["targets"].append({"scenario": t.scenario, "metric": t.metric, "target": t.value,
                               "sigma": t.sigma, "source": t.source, "uncalibrated": float(m_start[i]),
                               "calibrated": float(m[i]), "residual": float(m[i] - t.value)})
    return out


def markdown(rep):
    lines = ["| parameter | nominal | fitted | ratio | 1-sigma (rel.) | plausible? |",
             "|---|---|---|---|---|---|"]
    for n, d in rep["parameters"].items():
        sd = f"{100 * d['rel_std']:.0f} %" if d["rel_std"] is not None else "not identified"
        ok = "yes" if d["plausible"] else f"**no** (plausible: {d['why']})"
        lines.append(f"| `{n}` | {d['nominal']:.5g} | {d['fitted']:.5g} | {d['ratio']:.4g} | {sd} | {ok} |")
    lines += ["", "| scenario | metric | paper | uncalibrated | calibrated | residual |",
              "|---|---|---|---|---|---|"]
    for t in rep["targets"]:
        lines.append(f"| {t['scenario']} | `{t['metric']}` | ~{t['target']:g} s | "
                     f"{t['uncalibrated']:.3f} s | {t['calibrated']:.3f} s | {t['residual']:+.3f} s |")
    lines.append("")
    lines.append(f"chi^2 = {rep['chi2']:.3g} with {rep['dof']} degrees of freedom (sigma = "
                 f"{SIGMA_S:g} s per timing); {rep['iterations']} iterations, {rep['evaluations']} "
                 f"evaluations ({rep['status']}).")
    return "\n".join(lines)


def run(params=None, targets="all", max_iter=20, sets=None, log=print):
    """The calibration of ``gearlib calibrate``: ``(report, markdown table)``. ``targets``:
    "all" or comma-separated indices of :data:`PAPER_TARGETS`."""
    if targets == "all":
        chosen = PAPER_TARGETS
    else:
        try:
            idx = [int(i) for i in str(targets).split(",")]
        except ValueError:
            idx = [-1]
        if not idx or any(not 0 <= i < len(PAPER_TARGETS) for i in idx):
            raise GearlibError(f"--targets {targets}: give indices 0-{len(PAPER_TARGETS) - 1} "
                               f"separated by commas, or 'all': " + "; ".join(
                                   f"{i} {t.scenario} {t.metric}" for i, t in
                                   enumerate(PAPER_TARGETS)))
        chosen = [PAPER_TARGETS[i] for i in idx]
    cal = Calibration(targets=chosen, params=params or ("h_eff", "kp", "kI"), sets=sets)
    rep = fit(cal, max_iter=max_iter, log=log)
    rep["why"] = {"converged": "the next step changes every parameter by less than xtol",
                  "no damped step reduces the residual": "a local minimum within the runs' "
                  "accuracy: no damped step reduces the residual",
                  "maximum iterations": f"stopped after {max_iter} iterations; the last "
                  "accepted point is reported (more --max-iter may improve it)"}[rep["status"]]
    return rep, markdown(rep)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m gearlib.systems.chariot.calibrate",
                                 description="fit Chariot parameters to the paper's shift timings")
    ap.add_argument("--params", default="h_eff,kp,kI", help="comma-separated parameter names")
    ap.add_argument("--targets", default="all",
                    help="comma-separated indices (0-3) of the paper's timings to fit, or 'all'")
    ap.add_argument("--max-iter", type=int, default=20)
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    targets = PAPER_TARGETS if args.targets == "all" else \
        [PAPER_TARGETS[int(i)] for i in args.targets.split(",")]
    cal = Calibration(targets=targets, params=[s.strip() for s in args.params.split(",") if s.strip()])
    rep = fit(cal, max_iter=args.max_iter, log=lambda s: print(s, file=sys.stderr, flush=True))
    print(markdown(rep))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rep, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

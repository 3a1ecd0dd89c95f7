"""Cost of exact sensitivities of the Chariot shifts, as multiples of one plain simulation.

- forward: IDAS forward sensitivities for :data:`WRT5` (5 parameters) of the output speed at
  the end of the run;
- adjoint: the gradient of the same scalar for :data:`WRT20` (20 parameters) by the adjoint
  sweep, with its check against a forward directional derivative (the default,
  ``adjoint20``) and without it (``adjoint20_unchecked``: ``run(verify=False)``).

Both through :func:`gearlib.systems.chariot.scenarios.sensitivity` (steady start with its
parameter Jacobian, the taped run, the sweeps), against ``scenarios.run`` (a plain run) on the
same simulator, timed side by side in every repetition. At the sensitivity CLI's tolerance
(``rtol = 1e-10``, ``atol = 1e-12``) and at the simulation CLI's ``rtol = 1e-7`` for reference.
The first sensitivity call on a simulator builds the derivative integrators of every mode
(reported as ``*_cold``); the medians are of the later, warm calls.
"""
from __future__ import annotations

import functools
import warnings

from .harness import median, timed

#: model parameters of the Chariot (``gearlib params chariot``)
WRT5 = ["mu_k", "mu_s", "T_Lset", "kp", "J_L"]
WRT20 = ["J_m", "R_m", "L_m", "k_mt", "kp", "kI", "kd", "J_g2", "J_cd1", "J_cf1", "J_cd2",
         "J_cf2", "J_L", "mu_s", "mu_k", "k_c2L", "xi_s", "T_Lset", "h_eff", "t_ramp"]
assert set(WRT5) <= set(WRT20) and len(WRT20) == 20
#: output time of a fallback gradient when the adjoint of the end value fails (upshift: before
#: the high clutch locks at 5.45 s)
EARLY = {"upshift": 5.0}
#: the 20-parameter adjoint gradient's target, as a multiple of a plain run (issue 21)
ADJOINT_TARGET = {"upshift": 5.0, "downshift": 8.0}


def _simulator(rtol):
    from gearlib.simulate import Simulator
    from gearlib.systems.chariot import model
    return Simulator(model.build(), rtol=rtol, atol=rtol * 1e-2, dt=1e-3)


def _plain(sim, name, t_end):
    from gearlib.systems.chariot import scenarios
    return scenarios.run(name, sim, t_end=t_end)


def _sens(sim, name, output, wrt, mode, t_end, verify=True):
    from gearlib.systems.chariot import scenarios
    from gearlib.sensitivity import at
    if t_end is not None:  # shortened horizon (quick mode): the run stops at t_end
        sets = {"t_end": t_end}
    else:
        sets = None
    sens, res = scenarios.sensitivity_analysis(name, sim, [at(output[0], output[1])], wrt, sets)
    with warnings.catch_warnings():  # the fallback's warning: reported from mode_used
        warnings.simplefilter("ignore")
        out = sens.run(mode, verify=verify)
    out["parameters"] = res.parameters
    out["mode_used"] = sens.mode_used
    return out


def _cold(rec, log, sim, name, case, t_end, kinds, failed, fell_back, vals, pvals, k):
    """The first sensitivity call of ``kinds[k]`` on ``sim`` (it builds the derivative integrators
    of each mode): its time goes to ``rec``, its values to ``vals[k]`` and ``pvals``, a failure
    to ``failed[k]``, an adjoint computed in forward mode to ``fell_back``."""
    from gearlib.simulate import quiet_stderr
    wrt, mode, o = kinds[k]
    try:
        with quiet_stderr():
            s, out = timed(_sens, sim, name, o, wrt, mode, t_end, _verify(k))
    except Exception as exc:  # noqa: BLE001  (reported, not hidden)
        failed[k] = _short(exc)
        log(f"[sens] {case} {k} FAILED: {failed[k]}")
        return
    if out["mode_used"] != mode:
        fell_back.add(k)
        log(f"[sens] {case} {k}: the adjoint fell back to forward mode")
    rec.add(case, f"{k}_cold_s", s, "s", n=1,
            note="first call: builds the forward/adjoint integrators of each mode")
    vals[k] = out[f"{o[0]}@{o[1]:g}"]["d"]
    pvals.update(out["parameters"])


def sensitivities(rec, reps=3, scenarios=("upshift", "downshift"), tolerances=(1e-10, 1e-7),
                  t_end=None, log=print):
    horizon = t_end or 8.0
    output = ("output_speed_rpm", horizon)
    for name in scenarios:
        for rtol in tolerances:
            case = f"sens_{name}_rtol{rtol:.0e}"
            goal = ADJOINT_TARGET.get(name, 5.0)
            sim = _simulator(rtol)
            _plain(sim, name, t_end)  # builds the modes
            kinds = {"forward5": (WRT5, "forward", output), "adjoint20": (WRT20, "adjoint", output),
                     "adjoint20_unchecked": (WRT20, "adjoint", output)}
            failed = {}
            vals = {}
            pvals = {}
            fell_back = set()  # adjoint runs computed in forward mode (long stick-slip chatter)
            cold = functools.partial(_cold, rec, log, sim, name, case, t_end, kinds, failed,
                                     fell_back, vals, pvals)
            for k in list(kinds):
                cold(k)
            if "adjoint20" in failed and EARLY.get(name) and EARLY[name] < horizon:
                # the same gradient for an output before the failing part of the run
                kinds["adjoint20_early"] = (WRT20, "adjoint", (output[0], EARLY[name]))
                cold("adjoint20_early")
            P = []
            T = {k: [] for k in kinds}
            for rep in range(reps):
                P.append(timed(_plain, sim, name, t_end)[0])
                for k, (wrt, mode, o) in kinds.items():
                    if k in failed:
                        continue
                    T[k].append(timed(_sens, sim, name, o, wrt, mode, t_end, _verify(k))[0])
                log(f"[sens] {case} rep {rep + 1}/{reps}: plain {P[-1]:.2f} s, " + ", ".join(
                    f"{k} {v[-1]:.2f} s" for k, v in T.items() if v))
            rec.add(case, "plain_s", None, "s", samples=P,
                    note=f"scenarios.run at rtol {rtol:g}, atol {rtol * 1e-2:g}")
            for k, (wrt, mode, o) in kinds.items():
                what = (f"{mode} sensitivities of {o[0]}@{o[1]:g} w.r.t. {len(wrt)} parameters "
                        f"({', '.join(wrt)})")
                if mode == "adjoint":
                    what += ("; checked against a forward directional derivative" if _verify(k)
                             else "; without the check against forward mode (verify=False)")
                if k in fell_back:
                    what += ("; computed in forward mode: the run passes more than "
                             "ADJOINT_TRANSIENTS Stribeck transients")
                if k in failed:
                    rec.add(case, f"{k}_s", None, "s", note=f"FAILED: {failed[k]} ({what})")
                    rec.add(case, f"{k}_x_plain", None, "1", note="failed",
                            **({"target": f"<= {goal:g}", "met": False} if k == "adjoint20" else {}))
                    continue
                rec.add(case, f"{k}_s", None, "s", samples=T[k], note=what)
                ratios = [a / b for a, b in zip(T[k], P, strict=True)]
                extra = {}
                if k.startswith("adjoint20") and _verify(k):  # the target: what users get
                    extra = {"target": f"<= {goal:g}", "met": median(ratios) <= goal}
                rec.add(case, f"{k}_x_plain", None, "1", samples=ratios,
                        note="sensitivity wall / plain-run wall, per repetition", **extra)
            if "forward5" in vals and "adjoint20" in vals:
                # forward and adjoint on the 5 common parameters (a consistency check)
                f, a = vals["forward5"], vals["adjoint20"]
                worst, which = 0.0, None
                for w in WRT5:
                    d = abs(f[w] - a[w]) / max(abs(f[w]), abs(a[w]), 1e-300)
                    if d > worst:
                        worst, which = d, w
                rec.add(case, "forward_vs_adjoint_max_rel_diff", worst, "1",
                        note=f"on {', '.join(WRT5)}; largest for {which} "
                             f"(forward {f[which]:.6g}, adjoint {a[which]:.6g})" if which else "")
                # the same in scaled parameters p dy/dp, relative to the largest of them
                scaled = {w: (abs(pvals[w] * (f[w] - a[w])), abs(pvals[w] * f[w])) for w in WRT5}
                big = max(v[1] for v in scaled.values())
                w_max = max(scaled, key=lambda w: scaled[w][0])
                rec.add(case, "forward_vs_adjoint_scaled_diff", scaled[w_max][0] / big if big else 0.0,
                        "1", note=f"max |p (dy/dp_fwd - dy/dp_adj)| / max |p dy/dp_fwd| on "
                                  f"{', '.join(WRT5)}; largest for {w_max}")
    return rec


def _verify(kind):
    """Whether the adjoint of ``kind`` is checked against forward mode."""
    return not kind.endswith("_unchecked")


def _short(exc):
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    msg = lines[-1] if lines else repr(exc)
    return f"{type(exc).__name__}: {msg[:200]}"

"""Figures and generated tables of docs/validation.md.

    python docs/make_figures.py            # all figures (docs/figures/*.png) and tables (~1.5 min)
    python docs/make_figures.py --tables   # only refresh the generated tables in validation.md
    python docs/make_figures.py --saturation   # only the saturation-calibration table (seconds)

Every number in the generated blocks of ``docs/validation.md`` comes from here: the shift
metrics (:mod:`gearlib.systems.chariot.metrics`) of the two scenarios, run with the CLI's
simulator options, the one-parameter sensitivity runs (``scenarios.run(name, sim, {NAME:
value})``), the steady states against the hand calculation, the energy audit and the comparison
with the SciPy baseline (``benchmarks/scipy_chariot.py``).
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
FIG = os.path.join(HERE, "figures")
DOC = os.path.join(HERE, "validation.md")
sys.path.insert(0, ROOT)  # the benchmarks package

import gearlib  # noqa: E402
from gearlib.components.friction import FREE, STUCK  # noqa: E402
from gearlib.registry import get  # noqa: E402
from gearlib.steady import steady_state  # noqa: E402
from gearlib.systems.chariot import metrics, model, scenarios  # noqa: E402
from gearlib.systems.chariot.parameters import chariot_parameters  # noqa: E402
from gearlib.units import convert  # noqa: E402

P = chariot_parameters()
RPM = convert(1.0, "rad/s", "rpm")
LOW = P["n12"] * P["n34"] * P["n56"]
HIGH = P["n12"]
MODES = {"low": {"clutch_low": STUCK, "clutch_high": FREE},
         "high": {"clutch_low": FREE, "clutch_high": STUCK}}

#: what the paper says (Results and Discussion), per scenario and metric
PAPER = {
    "upshift": {
        "output_responds_s": "~3.8 s ('started to respond')",
        "output_moves_to_new_gear_s": "~3.8 s",
        "output_settles_s": "~5.5 s ('settled to a steady value')",
        "output_overshoot_pct": "slight overshoot (test and model)",
        "output_dip_rpm": "not described",
        "current_responds_s": "~3.4 s ('increase in motor current')",
        "current_rises_10pct_s": "~3.4 s",
        "current_max_A": "oscillation, similar magnitude",
        "torque_min_lbin": "oscillation during the shift",
        "torque_max_lbin": "oscillation during the shift",
        "torque_sign_change_s": "no sign change described",
        "motor_speed_min_rpm": "test: slight drop; model: no initial drop",
        "motor_speed_max_rpm": "overshoot after the shift",
        "lock_s": "not given",
    },
    "downshift": {
        "output_responds_s": "~3.3 s",
        "output_moves_to_new_gear_s": "~3.3 s",
        "output_within_10pct_s": "'rather quick drop'",
        "output_settles_s": "~3.8 s ('quickly settled')",
        "output_overshoot_pct": "very slight undershoot",
        "current_responds_s": "~3.3 s (slight increase)",
        "current_min_A": "momentary decrease 'down to zero'",
        "current_min_time_s": "after 3.3 s",
        "torque_min_lbin": "drops, changes sign (positive to negative)",
        "torque_sign_change_s": "during the drop",
        "motor_speed_max_rpm": "slight increase, then overshoot and return",
        "lock_s": "not given",
    },
}

#: one-parameter what-ifs: label -> (sets, why)
def sensitivity_cases():
    hd = 1e-7   # a tiny fixed dynamic gap: k_s h_d is then a constant separator-spring preload
    pre = {f"coil_{s}.{k}": v for s in ("low", "high")
           for k, v in (("h_d", hd), ("k_s", 0.05 * P["f_nmax"] / hd))}
    return {
        "baseline": ({}, "the parameter table"),
        "T_Lset = 400 lb-in": ({"T_Lset": convert(400.0, "lb.in", "N.m")},
                               "the dyno setting of the text instead of the measured 360 lb-in"),
        "mu_k = 0.07": ({"mu_k": 0.07}, "slip torque 55.4 instead of 49.0 N m"),
        "T_cmax_rated x 0.8": ({"T_cmax_rated": 0.8 * P["T_cmax_rated"]},
                               "h_eff recalibrated: slip torque 39.2 N m < T_L = 40.7 N m"),
        "kI x 3": ({"kI": 3 * P["kI"]}, "faster integral action"),
        "PID gains per rad/s": ({"kp": 0.01, "kI": 0.1, "kd": 0.001},
                                "Table II read per rad/s of error (docs/pid_gains.md)"),
        "J_g2 x 0.5": ({"J_g2": 0.5 * P["J_g2"]}, "a webbed instead of a solid bull gear"),
        "separator preload 5 %": (pre, "k_s h_d = 0.05 f_nmax in Eq. 16b (k_s not given)"),
        "Omega_stb = 1 rad/s": ({"Omega_stb": 1.0}, "a 1000x wider Stribeck curve"),
        "mu_s = mu_k": ({"mu_s": P["mu_k"] + 1e-4}, "no Stribeck drop (breakaway = sliding)"),
        "xi_s x 10": ({"xi_s": 10 * P["xi_s"]}, "10x structural damping"),
    }


SENS_COLUMNS = {
    "upshift": ["output_moves_to_new_gear_s", "lock_s", "output_settles_s",
                "output_overshoot_pct", "current_rises_10pct_s", "motor_speed_min_rpm",
                "motor_speed_max_rpm"],
    "downshift": ["output_responds_s", "lock_s", "output_settles_s", "current_min_A",
                  "torque_min_lbin", "motor_speed_max_rpm", "n_switches"],
}


def simulator(energy=False):
    return gearlib.Simulator(model.build(), energy=energy, **get("chariot").simulator_options)


# ---- formatting --------------------------------------------------------------------------------
def fmt(v, key=""):
    if v is None:
        return "never"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    unit = metrics.METRICS.get(key, ("", ""))[1]
    if unit == "s":
        return f"{v:.3f} s"
    if unit == "%":
        return f"{v:.2f} %"
    if unit == "rpm":
        return f"{v:.1f} rpm"
    if unit == "A":
        return f"{v:.2f} A"
    if unit == "lb.in":
        return f"{v:.0f} lb-in"
    return f"{v:.4g}"


def replace_block(text, name, body):
    begin = f"<!-- BEGIN GENERATED {name} (python docs/make_figures.py) -->"
    end = f"<!-- END GENERATED {name} -->"
    if begin not in text:
        raise KeyError(f"validation.md has no block {name}")
    a, b = text.index(begin) + len(begin), text.index(end)
    return text[:a] + "\n" + body.rstrip("\n") + "\n" + text[b:]


# ---- steady states -------------------------------------------------------------------------
def steady(sim, gear, sets=None):
    params, _ = scenarios.model_params(sim, sets or {})
    params.update({"low": dict(V_low_0=24.0, V_high_0=0.0),
                   "high": dict(V_low_0=0.0, V_high_0=24.0)}[gear])
    return steady_state(sim, MODES[gear], 0.0, guess={"motor1.rotor.w": P["Omega_set"]},
                        params=params)


def hand(gear, omega_set=None, T_L=None):
    """Output speed [rpm] from the tooth counts and per-motor current [A] from the torque
    balance 2 k_t I = ratio T_Lset tanh(V_d ratio Omega_set)."""
    r = LOW if gear == "low" else HIGH
    w = P["Omega_set"] if omega_set is None else omega_set
    T = P["T_Lset"] if T_L is None else T_L
    return r * w * RPM, T * math.tanh(P["V_d"] * r * w) * r / (2 * P["k_mt"])


def steady_table(sim):
    rows = ["| quantity | low gear: hand | low gear: model | high gear: hand | high gear: model |",
            "|---|---|---|---|---|"]
    vals = {}
    for g in ("low", "high"):
        ss = steady(sim, g)
        w_h, i_h = hand(g)
        vals[g] = dict(w_h=w_h, w_m=-ss["load.w"] * RPM, i_h=i_h,
                       i_m=0.5 * (ss["motor1.inductor.i"] + ss["motor2.inductor.i"]),
                       i1=ss["motor1.inductor.i"], i2=ss["motor2.inductor.i"],
                       tq=ss["shaft_c2L.tau"] * convert(1, "N.m", "lb.in"),
                       tq_h=P["T_Lset"] * math.tanh(P["V_d"] * (LOW if g == "low" else HIGH)
                                                    * P["Omega_set"]) * convert(1, "N.m", "lb.in"))
    lo, hi = vals["low"], vals["high"]
    rows.append(f"| output speed at 800 rpm [rpm] | 800 x 16/63 x 20/42 x 21/41 = {lo['w_h']:.6f} | "
                f"{lo['w_m']:.6f} | 800 x 16/63 = {hi['w_h']:.6f} | {hi['w_m']:.6f} |")
    rows.append(f"| output torque [lb-in] | T_Lset tanh(V_d Omega_L) = {lo['tq_h']:.3f} | {lo['tq']:.3f} | "
                f"{hi['tq_h']:.3f} | {hi['tq']:.3f} |")
    rows.append(f"| per-motor current [A] | ratio T_L / (2 k_t) = {lo['i_h']:.6f} | {lo['i_m']:.6f} "
                f"(motors {lo['i1']:.7f}, {lo['i2']:.7f}) | {hi['i_h']:.6f} | {hi['i_m']:.6f} "
                f"(motors {hi['i1']:.7f}, {hi['i2']:.7f}) |")
    rel = max(abs(v["w_m"] / v["w_h"] - 1) for v in vals.values())
    reli = max(abs(v["i_m"] / v["i_h"] - 1) for v in vals.values())
    rows.append("")
    rows.append(f"Largest relative difference: output speed {rel:.1e}, mean motor current {reli:.1e}.")
    return "\n".join(rows), vals


def fig_steady(sim, path):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    ws = np.linspace(600.0, 1000.0, 5)
    Ts = np.linspace(200.0, 450.0, 6)
    for g, col in (("low", "C0"), ("high", "C1")):
        wm = [-steady(sim, g, {"Omega_set": w / RPM})["load.w"] * RPM for w in ws]
        wline = np.linspace(580, 1020, 50)
        axes[0].plot(wline, [hand(g, w / RPM)[0] for w in wline], color=col, lw=1,
                     label=f"{g} gear: tooth counts x motor speed")
        axes[0].plot(ws, wm, "o", color=col, mfc="none", label=f"{g} gear: gearlib steady state")
        im = []
        for T in Ts:
            ss = steady(sim, g, {"T_Lset": convert(T, "lb.in", "N.m")})
            im.append(ss["motor1.inductor.i"])
        Tline = np.linspace(190, 460, 50)
        axes[1].plot(Tline, [hand(g, None, convert(T, "lb.in", "N.m"))[1] for T in Tline],
                     color=col, lw=1, label=f"{g} gear: ratio T_L tanh / (2 k_t)")
        axes[1].plot(Ts, im, "o", color=col, mfc="none", label=f"{g} gear: gearlib (motor 1)")
    axes[0].set_xlabel("motor set point [rpm]")
    axes[0].set_ylabel("output speed [rpm]")
    axes[1].set_xlabel("dynamometer setting T_Lset [lb-in]")
    axes[1].set_ylabel("per-motor current [A]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Steady states: model against the hand calculation", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---- scenario figures ------------------------------------------------------------------------
PAPER_MARKS = {"upshift": {"output": [3.8, 5.5], "current": [3.4]},
               "downshift": {"output": [3.3, 3.8], "current": [3.3]}}


def fig_scenario(res, name, m, path):
    """Like the paper's Figs. 9 (upshift) and 10 (downshift): clutch voltages, output speed and
    torque, motor current and speed; dashed: the instants the paper reports, dotted: ours."""
    import matplotlib.pyplot as plt
    panels = [("v_clutch_low_V", "(a) low-speed clutch [V]"),
              ("v_clutch_high_V", "(b) high-speed clutch [V]"),
              ("output_speed_rpm", "(c) output speed [rpm]"),
              ("output_torque_lbin", "(d) output torque [lb-in]"),
              ("motor_current_A", "(e) motor current [A]"),
              ("motor_speed_rpm", "(f) motor speed [rpm]")]
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    ours = {"output": [m["output_moves_to_new_gear_s"], m["output_settles_s"]],
            "current": [m["current_rises_10pct_s"] if name == "upshift" else m["current_responds_s"]]}
    for ax, (sig, label) in zip(axes.ravel(), panels, strict=True):
        ax.plot(res.time, res[sig], lw=0.9)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        key = "output" if sig.startswith("output_speed") else "current" if "current" in sig else None
        if key:
            for k, tp in enumerate(PAPER_MARKS[name][key]):
                ax.axvline(tp, color="k", ls="--", lw=0.8, label="paper" if k == 0 else None)
            for k, to in enumerate(ours[key]):
                if to is not None:
                    ax.axvline(to, color="C3", ls=":", lw=1.0, label="gearlib metric" if k == 0 else None)
            ax.legend(fontsize=7, loc="best")
    axes[1, 1].axhline(0.0, color="0.5", lw=0.5)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
        ax.set_xlim(2.5, 8.0)
    title = {"upshift": "Upshift (cf. paper Fig. 9): low -> high gear, 1 s cross-ramp at 3 s",
             "downshift": "Downshift (cf. paper Fig. 10): high -> low gear, 1 s cross-ramp at 3 s"}
    fig.suptitle(f"{title[name]} (gearlib)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fig_zoom(res, name, path):
    """Clutch slip speeds, torques and modes during the shift."""
    import matplotlib.pyplot as plt
    t0, t1 = (2.9, 5.8) if name == "upshift" else (3.2, 3.7)
    sel = (res.time >= t0) & (res.time <= t1)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    t = res.time[sel]
    for c, lab in (("clutch_low", "low-speed clutch"), ("clutch_high", "high-speed clutch")):
        axes[0].plot(t, res[f"{c}.w_rel"][sel], lw=0.9, label=lab)
        axes[1].plot(t, res[f"{c}.tau"][sel], lw=0.9, label=lab)
    axes[1].plot(t, res["shaft_c2L.tau"][sel], lw=0.9, color="k", label="output shaft")
    axes[2].step(t, res["paper_mode"][sel], where="post", lw=0.9)
    axes[0].set_ylabel("slip speed w_rel [rad/s]", fontsize=8)
    axes[1].set_ylabel("torque [N m]", fontsize=8)
    axes[2].set_ylabel("paper mode (1 I ... 4 IV)", fontsize=8)
    axes[2].set_yticks([1, 2, 3, 4])
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.suptitle(f"{name}: clutch slip, torques and modes", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---- energy ----------------------------------------------------------------------------------
def _trapz(t, y):
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])


def energy_breakdown(res):
    """Energy [J] dissipated per group of components (trapezoidal integration of the declared
    powers on the output samples) and the audit residual."""
    t = res.time
    groups = {
        "motor armatures (R_m i^2)": sum(P["R_m"] * res[f"motor{k}.inductor.i"] ** 2 for k in (1, 2)),
        "clutch coils (R_c i^2)": sum(P["R_c"] * res[f"coil_{s}.i"] ** 2 for s in ("low", "high")),
        "clutch friction (tau w_rel)": sum(res[f"clutch_{s}.tau"] * res[f"clutch_{s}.w_rel"]
                                           for s in ("low", "high")),
        "dynamometer (T_L w)": res["dyno.tau"] * res["load.w"],
        "shaft damping (xi_s k w_rel^2)": sum(P["xi_s"] * P[k] * res[f"shaft_{s}.w_rel"] ** 2
                                              for s, k in (("mc1", "k_mc1"), ("c1c2", "k_c1c2"),
                                                           ("sl", "k_sl"), ("c2L", "k_c2L"))),
    }
    out = {k: float(_trapz(t, v)[-1]) for k, v in groups.items()}
    S, Ein, Eout = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    resid = (S - S[0]) - (Ein - Eout)
    return out, dict(supplied=float(Ein[-1]), dissipated=float(Eout[-1]),
                     stored0=float(S[0]), stored1=float(S[-1]),
                     residual=float(np.max(np.abs(resid))),
                     throughput=float(max(np.max(np.abs(Ein)), np.max(np.abs(Eout)))))


def fig_energy(res_by_name, path):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for j, (name, res) in enumerate(res_by_name.items()):
        S, Ein, Eout = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
        ax = axes[0, j]
        ax.plot(res.time, Ein, label="supplied (sources)")
        ax.plot(res.time, Eout, label="dissipated")
        ax.plot(res.time, S - S[0], label="stored - stored(0)")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("energy [J]", fontsize=8)
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
        thr = max(np.max(np.abs(Ein)), np.max(np.abs(Eout)))
        ax = axes[1, j]
        ax.plot(res.time, ((S - S[0]) - (Ein - Eout)) / thr, lw=0.8)
        ax.set_ylabel("(dE_stored - E_in + E_out) / throughput", fontsize=8)
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    fig.suptitle("Energy audit (rtol = 1e-7)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---- baseline -------------------------------------------------------------------------------
def fig_baseline(gl, sp, path):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex="col")
    for j, name in enumerate(("upshift", "downshift")):
        g, b = gl[name], sp[name]
        tg = np.linspace(2.5, 8.0, 5501)
        for i, sig in enumerate(("output_speed_rpm", "output_torque_lbin")):
            ax = axes[i, j]
            ax.plot(g.time, g[sig], lw=1.6, label="gearlib")
            ax.plot(b.time, getattr(b, sig), lw=0.8, ls="--", label="SciPy baseline")
            d = np.interp(tg, g.time, g[sig]) - np.interp(tg, b.time, getattr(b, sig))
            ax.set_title(f"{name}: {sig} (max |diff| on a 1 ms grid {np.max(np.abs(d)):.2g})",
                         fontsize=8)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
            ax.set_xlim(2.5, 8.0)
        axes[1, j].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def baseline_table(gl, sp):
    rows = ["| | upshift | downshift |", "|---|---|---|"]
    cells = {}
    for name in ("upshift", "downshift"):
        g, b = gl[name], sp[name]
        dt = [abs(e.time - be[0]) for e, be in zip(g.events, b.events, strict=False)]
        same = [(e.component, e.from_mode, e.to_mode) for e in g.events]
        codes = {"free": FREE, "forward": 1, "backward": -1, "stuck": STUCK}
        other = [({1: "clutch_low", 2: "clutch_high"}[c], codes[f], codes[to]) for _, c, f, to in b.events]
        tg = np.linspace(0.0, 8.0, 8001)
        dspeed = np.max(np.abs(np.interp(tg, g.time, g["output_speed_rpm"])
                               - np.interp(tg, b.time, b.output_speed_rpm)))
        cells[name] = [f"{len(g.events)} / {b.n_switches}", "yes" if same == other else "NO",
                       f"{max(dt):.1e} s (first, engaging event); others <= {sorted(dt)[-2]:.1e} s",
                       f"{g['output_speed_rpm'][-1]:.5f} / {b.output_speed_rpm[-1]:.5f} rpm",
                       f"{dspeed:.1e} rpm"]
    labels = ["switches gearlib / SciPy", "same sequence (clutch, from, to)",
              "largest switch-time difference", "output speed at 8 s gearlib / SciPy",
              "largest output-speed difference (1 ms grid, 0-8 s)"]
    for k, lab in enumerate(labels):
        rows.append(f"| {lab} | {cells['upshift'][k]} | {cells['downshift'][k]} |")
    return "\n".join(rows)


# ---- sensitivity ------------------------------------------------------------------------------
def sensitivity(sim):
    out = {}
    for label, (sets, _why) in sensitivity_cases().items():
        out[label] = {}
        for name in ("upshift", "downshift"):
            try:
                r = scenarios.run(name, sim, sets)
                out[label][name] = (metrics.shift_metrics(r, name), r)
            except gearlib.GearlibError as exc:
                out[label][name] = (None, str(exc).splitlines()[0][:90])
    return out


def sensitivity_tables(sens):
    text = []
    for name in ("upshift", "downshift"):
        cols = SENS_COLUMNS[name]
        rows = ["| case | " + " | ".join(c for c in cols) + " |",
                "|---|" + "---|" * len(cols)]
        for label, (_sets, why) in sensitivity_cases().items():
            m, extra = sens[label][name]
            if m is None:
                rows.append(f"| {label} ({why}) | " + f"fails: {extra} |" + " |" * (len(cols) - 1))
            else:
                rows.append(f"| {label} ({why}) | " + " | ".join(fmt(m[c], c) for c in cols) + " |")
        text.append(f"**{name}**\n\n" + "\n".join(rows))
    return "\n\n".join(text)


def fig_sensitivity(sens, path):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    show_up = ["baseline", "T_Lset = 400 lb-in", "mu_k = 0.07", "kI x 3", "separator preload 5 %"]
    show_dn = ["baseline", "kI x 3", "xi_s x 10", "mu_s = mu_k"]
    for label in show_up:
        m, r = sens[label]["upshift"]
        if m is None:
            continue
        axes[0, 0].plot(r.time, r["output_speed_rpm"], lw=0.9, label=label)
        axes[1, 0].plot(r.time, r["motor_current_A"], lw=0.9, label=label)
    for label in show_dn:
        m, r = sens[label]["downshift"]
        if m is None:
            continue
        axes[0, 1].plot(r.time, r["output_speed_rpm"], lw=0.9, label=f"{label} ({m['n_switches']} switches)")
        axes[1, 1].plot(r.time, r["output_torque_lbin"], lw=0.7, label=label)
    axes[0, 0].set_title("upshift", fontsize=9)
    axes[0, 1].set_title("downshift", fontsize=9)
    axes[0, 0].set_ylabel("output speed [rpm]")
    axes[1, 0].set_ylabel("motor current [A]")
    axes[0, 1].set_ylabel("output speed [rpm]")
    axes[1, 1].set_ylabel("output torque [lb-in]")
    axes[0, 0].set_xlim(2.8, 8.0)
    axes[1, 0].set_xlim(2.8, 8.0)
    axes[0, 1].set_xlim(3.0, 6.0)
    axes[1, 1].set_xlim(3.2, 3.8)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---- the saturation calibration -----------------------------------------------------------------
def saturation_model():
    """The Chariot with the other reading of the 70 lb-ft rating: each coil keeps the nominal
    gap ``h0`` of Table IV and saturates at the current ``I_sat`` that gives the rated static
    torque at 24 V (``calibrate_static_torque(by="saturation")``); everything else as
    :func:`gearlib.systems.chariot.model.build`. Returns ``(model, I_sat, L_c / R_c)``."""
    from gearlib.components.actuators import ElectromagneticActuator, calibrate_static_torque
    from gearlib.components.loads import TanhDynamometer
    from gearlib.components.rotational import Inertia
    from gearlib.components.blocks import TimeTable
    from gearlib.components.electrical import SignalVoltage
    m, Pm = model.model_parameters("chariot")
    model.drive(m, Pm)
    model.gearbox(m, Pm)
    m.load = Inertia(J=Pm["J_L"])
    m.dyno = TanhDynamometer(T_set=Pm["T_Lset"], V_d=Pm["V_d"])
    model.clutches(m, Pm)
    m.connect(m.shaft_c2L.flange_b, m.load.flange_a)
    m.connect(m.load.flange_b, m.dyno.flange)
    coil = dict(A_p=P["A_p"], N_w=P["N_w"], h0=P["h0"], R_c=P["R_c"], mu0=P["mu0"])
    I_sat = calibrate_static_torque(T_static=P["T_cmax_rated"], V=P["V_cmax"], mu_s=P["mu_s"],
                                    by="saturation", n_disks=P["N_d"], r_outer=P["R_o"],
                                    r_inner=P["R_d"], **coil)
    for side, clutch in (("low", m.clutch_low), ("high", m.clutch_high)):
        src = m.add(f"v_{side}", TimeTable(times=[Pm["t_shift"], Pm["t_shift"] + Pm["t_ramp"]],
                                           values=[Pm[f"V_{side}_0"], Pm[f"V_{side}_1"]]))
        supply = m.add(f"coil_supply_{side}", SignalVoltage())
        ema = m.add(f"coil_{side}", ElectromagneticActuator(**coil, I_sat=I_sat))
        m.connect(src.y, supply.v_in)
        m.connect(supply.p, ema.p)
        m.connect(ema.n, supply.n)
        m.connect(supply.n, m.ground.p)
        m.connect(ema.fn, clutch.fn_in)
    tau = P["mu0"] * P["A_p"] * P["N_w"] ** 2 / (2 * P["h0"]) / P["R_c"]
    return m, I_sat, tau


def saturation_run():
    """The upshift with the saturation calibration (:func:`saturation_model`) beside the
    parameter table's effective gap: coil time constant, release and lock instants, whether
    both clutches are ever stuck at once (mode IV), the motor speed minimum."""
    rows = {}
    m, I_sat, tau = saturation_model()
    for label, sim in (("effective gap h_eff (the parameter table)", simulator()),
                       ("nominal gap h0, saturated at I_sat",
                        gearlib.Simulator(m, **get("chariot").simulator_options))):
        r = scenarios.run("upshift", sim)
        lo, hi = r["clutch_low.mode"], r["clutch_high.mode"]
        rel = [e.time for e in r.events if e.component == "clutch_low" and e.from_mode == STUCK]
        stick = [e.time for e in r.events if e.component == "clutch_low" and e.to_mode == STUCK]
        lock = [e.time for e in r.events if e.component == "clutch_high" and e.to_mode == STUCK]
        ms = metrics.shift_metrics(r, "upshift")
        rows[label] = dict(release=rel[0] if rel else None, last_release=rel[-1] if rel else None,
                           resticks=stick, lock=lock[-1] if lock else None,
                           double=bool(np.any((lo == STUCK) & (hi == STUCK))),
                           w_min=ms["motor_speed_min_rpm"], w_max=ms["motor_speed_max_rpm"],
                           moves=ms["output_moves_to_new_gear_s"], settles=ms["output_settles_s"],
                           overshoot=ms["output_overshoot_pct"],
                           switches=ms["n_switches"])
    return rows, I_sat, tau


def saturation_table(sat):
    rows, I_sat, tau = sat
    tau_eff = P["L_c"] / P["R_c"]
    out = [f"Saturation current `I_sat = {I_sat:.4f} A` (the steady 24-V current is "
           f"{P['I_cmax']:.4f} A); coil time constant `L_c/R_c = {tau:.3f} s` with `h0`, "
           f"{tau_eff:.4f} s with `h_eff`.", "",
           "| upshift | low clutch releases | high clutch locks | both stuck at once (mode IV) "
           "| motor speed min / max | output moves to the new gear | output settles "
           "| output overshoot | switches |",
           "|---|---|---|---|---|---|---|---|---|"]
    for label, v in rows.items():
        rel = fmt(v["release"], "lock_s")
        if v["resticks"]:
            rel += (" (sticks again at " + ", ".join(f"{t:.3f}" for t in v["resticks"])
                    + f" s, released for good at {v['last_release']:.3f} s)")
        out.append(f"| {label} | {rel} | {fmt(v['lock'], 'lock_s')} | "
                   f"{'yes' if v['double'] else 'no'} | {fmt(v['w_min'], 'motor_speed_min_rpm')} / "
                   f"{fmt(v['w_max'], 'motor_speed_max_rpm')} | {fmt(v['moves'], 'lock_s')} | "
                   f"{fmt(v['settles'], 'lock_s')} | "
                   f"{fmt(v['overshoot'], 'output_overshoot_pct')} | {v['switches']} |")
    return "\n".join(out)


# ---- Eq. 10 ------------------------------------------------------------------------------------
def matrix_table(sim):
    """Largest relative difference between the linearised model and Eq. 10 (bull gear once)."""
    from gearlib.components.friction import BACKWARD, FORWARD
    from gearlib.linear import mechanical_matrices
    from gearlib.systems.chariot.parameters import paper_matrices
    q = ["motor1.rotor.phi", "cd1.phi", "cf1.phi", "cd2.phi", "cf2.phi", "load.phi"]
    cases = [("I (both sliding forward)", (FORWARD, FORWARD), [0, 1, 2, 3, 4, 5], {}),
             ("I (both open)", (FREE, FREE), [0, 1, 2, 3, 4, 5], {}),
             ("I (low backward, high forward)", (BACKWARD, FORWARD), [0, 1, 2, 3, 4, 5], {}),
             ("II (low gear, clutch 1 stuck), q_II", (STUCK, FREE), [0, 1, 3, 4, 5], {2: 1}),
             ("III (high gear, clutch 2 stuck), q_III", (FREE, STUCK), [0, 2, 1, 3, 5], {4: 3})]
    M6, K6 = paper_matrices(P)
    rows = ["| mode | coordinates | max rel. diff. M | K | C vs xi_s K | natural frequencies [Hz] |",
            "|---|---|---|---|---|---|"]

    def rel(A, B):
        return float(np.max(np.abs(A - B)) / np.max(np.abs(B)))

    for label, combo, keep, merge in cases:
        T = np.eye(6)[:, keep].copy()
        for a, b in merge.items():
            T[a, keep.index(b)] = 1.0
        Mr, Kr = T.T @ M6 @ T, T.T @ K6 @ T
        mm = mechanical_matrices(sim, combo, [q[k] for k in keep])
        f = ", ".join(f"{x:.1f}" for x in mm.natural_frequencies())
        rows.append(f"| {label} | {', '.join(q[k] for k in keep)} | {rel(mm.M, Mr):.1e} | "
                    f"{rel(mm.K, Kr):.1e} | {rel(mm.C, P['xi_s'] * Kr):.1e} | {f} |")
    return "\n".join(rows)


def closed_loop_table(sim):
    """Eigenvalues of the whole model (motors, PIDs, coils, shafts) linearised at the steady
    state of each gear (gearlib.linear.state_space)."""
    from gearlib.linear import state_space
    rows = ["| gear | slowest decaying real mode | oscillatory modes: frequency [Hz] (damping ratio) |",
            "|---|---|---|"]
    for g in ("low", "high"):
        params, _ = scenarios.model_params(sim, {})
        params.update({"low": dict(V_low_0=24.0, V_high_0=0.0),
                       "high": dict(V_low_0=0.0, V_high_0=24.0)}[g])
        lin = state_space(sim, MODES[g], at=steady(sim, g), params=params)
        ev = lin.eigenvalues()
        scale = np.max(np.abs(ev))
        real = sorted(e.real for e in ev if abs(e.imag) < 1e-9 * scale and e.real < -1e-6)
        osc = sorted({(round(abs(e) / (2 * np.pi), 1), round(-e.real / abs(e), 4))
                      for e in ev if e.imag > 1e-9 * scale})
        slow = max(real)
        rows.append(f"| {g} | {slow:.3f} 1/s (time constant {-1 / slow:.2f} s) | "
                    + ", ".join(f"{f} ({z})" for f, z in osc) + " |")
    return "\n".join(rows)


# ---- the metric table --------------------------------------------------------------------------
TABLE_ROWS = {
    "upshift": ["output_responds_s", "output_dip_rpm", "output_moves_to_new_gear_s", "lock_s",
                "output_settles_s", "output_overshoot_pct", "current_responds_s",
                "current_rises_10pct_s", "current_max_A", "torque_min_lbin", "torque_max_lbin",
                "torque_sign_change_s", "motor_speed_min_rpm", "motor_speed_max_rpm",
                "motor_speed_settles_s", "n_switches"],
    "downshift": ["output_responds_s", "lock_s", "output_within_10pct_s", "output_settles_s",
                  "output_overshoot_pct", "current_responds_s", "current_max_A", "current_min_A",
                  "current_min_time_s", "torque_min_lbin", "torque_max_lbin",
                  "torque_sign_change_s", "motor_speed_min_rpm", "motor_speed_max_rpm",
                  "motor_speed_settles_s", "n_switches"],
}


def metric_table(m_by_name):
    out = []
    for name in ("upshift", "downshift"):
        m = m_by_name[name]
        rows = ["| metric (definition) | paper | gearlib |", "|---|---|---|"]
        for key in TABLE_ROWS[name]:
            desc = metrics.METRICS[key][0]
            rows.append(f"| `{key}`: {desc} | {PAPER[name].get(key, '')} | {fmt(m[key], key)} |")
        out.append(f"**{name}**\n\n" + "\n".join(rows))
    return "\n\n".join(out)


def energy_table(bd):
    rows = ["| | upshift | downshift |", "|---|---|---|"]
    keys = list(bd["upshift"][0])
    for k in keys:
        rows.append(f"| dissipated in {k} | {bd['upshift'][0][k]:.4g} J | {bd['downshift'][0][k]:.4g} J |")
    for k, lab in (("dissipated", "dissipated, total (audit integral)"),
                   ("supplied", "supplied by the voltage sources"),
                   ("stored0", "stored at 0 s"), ("stored1", "stored at 8 s")):
        rows.append(f"| {lab} | {bd['upshift'][1][k]:.2f} J | {bd['downshift'][1][k]:.2f} J |")
    rows.append("| max residual / throughput | "
                + " | ".join(f"{bd[n][1]['residual']:.1e} J / {bd[n][1]['throughput']:.0f} J = "
                             f"{bd[n][1]['residual'] / bd[n][1]['throughput']:.1e}"
                             for n in ("upshift", "downshift")) + " |")
    return "\n".join(rows)


def write_blocks(blocks):
    """Replace the generated blocks {name: markdown} of validation.md."""
    with open(DOC) as fh:
        text = fh.read()
    for name, body in blocks.items():
        text = replace_block(text, name, body)
    with open(DOC, "w") as fh:
        fh.write(text)
    print(f"updated {DOC}: {', '.join(blocks)}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", action="store_true", help="only refresh the generated tables")
    ap.add_argument("--saturation", action="store_true",
                    help="only refresh the saturation-calibration table (a few seconds)")
    args = ap.parse_args(argv)
    if args.saturation:
        write_blocks({"SATURATION": saturation_table(saturation_run())})
        return
    import matplotlib
    matplotlib.use("Agg")
    from benchmarks import scipy_chariot as sc
    os.makedirs(FIG, exist_ok=True)
    sim = simulator()
    esim = simulator(energy=True)
    runs = {n: scenarios.run(n, esim) for n in ("upshift", "downshift")}
    mets = {n: metrics.shift_metrics(r, n) for n, r in runs.items()}
    base = {"upshift": sc.simulate_upshift(), "downshift": sc.simulate_downshift()}
    sens = sensitivity(sim)
    steady_md, _ = steady_table(sim)
    bd = {n: energy_breakdown(r) for n, r in runs.items()}
    write_blocks({"MATRICES": matrix_table(sim), "CLOSED LOOP": closed_loop_table(sim),
                  "STEADY": steady_md, "METRICS": metric_table(mets),
                  "SENSITIVITY": sensitivity_tables(sens),
                  "SATURATION": saturation_table(saturation_run()),
                  "ENERGY": energy_table(bd), "BASELINE": baseline_table(runs, base)})
    if args.tables:
        return
    for n, r in runs.items():
        fig_scenario(r, n, mets[n], os.path.join(FIG, f"{n}.png"))
        fig_zoom(r, n, os.path.join(FIG, f"{n}_clutches.png"))
    fig_steady(sim, os.path.join(FIG, "steady_states.png"))
    fig_energy(runs, os.path.join(FIG, "energy.png"))
    fig_baseline(runs, base, os.path.join(FIG, "scipy_baseline.png"))
    fig_sensitivity(sens, os.path.join(FIG, "sensitivity.png"))
    print(f"wrote figures to {FIG}")


if __name__ == "__main__":
    main()

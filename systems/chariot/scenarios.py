"""Chariot scenarios (paper "Results and Discussion"): 1-s cross-ramp up- and downshifts at 3 s
from a steady state at 800 rpm motor speed, simulated to 8 s.

The CSV columns the CLI writes (paper units at this boundary, converted explicitly):
``time_s, v_clutch_low_V, v_clutch_high_V, output_speed_rpm, output_torque_lbin,
motor_current_A, motor_speed_rpm, paper_mode``, then further signals. Output speed is positive
in the driving direction (the output turns opposite to the motors, Eq. 3); output torque is the
torque in the output shaft k_c2L (the torque meter), positive when driving the dynamometer;
current and speed are per motor; ``paper_mode`` is the paper's mode I-IV (Eq. 19) as 1-4, not
an MSL mode code like ``clutch_low.mode``. The model's own signals (``load.w``, ...) are in SI
with the model's signs: every shaft turns positive in the motors' direction.
"""
from __future__ import annotations

import fnmatch

import numpy as np

from gearlib.components.friction import STUCK, FREE
from gearlib.expressions import evaluate
from gearlib.steady import steady_state
from gearlib.units import convert

from .parameters import chariot_parameters

RPM = convert(1.0, "rad/s", "rpm")
LBIN = convert(1.0, "N.m", "lb.in")

#: (initial gear, clutch modes at the start, voltages before/after the shift)
SCENARIOS = {
    "upshift": dict(gear="low", mode={"clutch_low": STUCK, "clutch_high": FREE},
                    description="low -> high gear, 1 s cross-ramp at 3 s (paper Fig. 9)"),
    "downshift": dict(gear="high", mode={"clutch_low": FREE, "clutch_high": STUCK},
                      description="high -> low gear, 1 s cross-ramp at 3 s (paper Fig. 10)"),
}


def schedule_params(name, p):
    """Voltage schedule of a scenario as model parameters."""
    V = p["V_cmax"]
    if name == "upshift":
        return {"V_low_0": V, "V_low_1": 0.0, "V_high_0": 0.0, "V_high_1": V}
    return {"V_low_0": 0.0, "V_low_1": V, "V_high_0": V, "V_high_1": 0.0}


_FROM_STEADY = ("the scenario starts from the steady state at the motors' speed set point "
                "Omega_set and the load T_Lset, which sets every start value; set those instead")
#: what every scenario run sets itself, so that ``--set`` cannot: fnmatch pattern -> reason
FIXED = {"*.w0": _FROM_STEADY, "*.phi0": _FROM_STEADY, "*.i0": _FROM_STEADY,
         "pid*.I_start": _FROM_STEADY}


def fixed_reason(name):
    """Why a scenario run cannot take ``--set name``, or None."""
    return next((why for pat, why in FIXED.items() if fnmatch.fnmatchcase(name, pat)), None)


def model_params(sim, sets):
    """Values of the model parameters from ``--set`` names of the parameter table.

    Names of the model are set directly; other table names (geometry inputs such as ``b_g12``)
    are applied to the table, whose derived entries then follow."""
    model_names = {e[0] for e in sim.flat.free}
    for k in sets:
        why = fixed_reason(k)
        if why:
            from gearlib.errors import ParameterError
            raise ParameterError(f"--set {k}: {why}")
    table_sets = {k: v for k, v in sets.items() if k not in model_names}
    try:
        p = chariot_parameters(table_sets)
    except KeyError as exc:
        from gearlib.errors import ParameterError
        raise ParameterError(str(exc).strip('"')) from None
    out = {k: p[k] for k in model_names if k in p}
    out.update({k: v for k, v in sets.items() if k in model_names})
    return out, p


def run(name, sim, sets=None, t_end=None, tape=False):
    """Steady state in the initial gear, then the shift; returns Results with the paper's
    signals attached (see module docstring). With ``tape``, the run is recorded for
    sensitivities (``res.tape``) and ``res.start`` holds what the start depends on."""
    if name not in SCENARIOS:
        from gearlib.errors import GearlibError
        raise GearlibError(f"no Chariot scenario {name!r}; scenarios: {', '.join(SCENARIOS)}")
    sets = dict(sets or {})
    params, p = model_params(sim, sets)
    for k, v in schedule_params(name, p).items():
        params.setdefault(k, v)
    sc = SCENARIOS[name]
    w = p["Omega_set"]
    ss = steady_state(sim, sc["mode"], 0.0, guess={"motor1.rotor.w": w}, params=params)
    res = sim.run(t_end or p["t_end"], params=params, initial_mode=sc["mode"], initial_state=ss,
                  tape=tape)
    if tape:
        res.start = (sc["mode"], ss, params)
    attach_signals(res)
    return res


#: the heat flow of both clutch packs [W], an expression of the model's signals
CLUTCH_POWER = "clutch_low.tau*clutch_low.w_rel + clutch_high.tau*clutch_high.w_rel"


def signal(name):
    """The scenario's derived signals as expressions of model variables (for sensitivities and
    optimisation), in the CSV units; None for other names."""
    from gearlib.symbolic import lookup  # noqa: F401  (documentation of the symbols used)
    v = _VARS
    if not v:
        return None
    exprs = {
        "output_speed_rpm": lambda: -v["load.w"] * RPM,
        "output_torque_lbin": lambda: v["shaft_c2L.tau"] * LBIN,
        "motor_current_A": lambda: v["motor1.inductor.i"],
        "motor_speed_rpm": lambda: v["motor1.rotor.w"] * RPM,
        "v_clutch_low_V": lambda: v["coil_supply_low.v"],
        "v_clutch_high_V": lambda: v["coil_supply_high.v"],
        # power dissipated in both clutches [W] and the output torque error to the load [N.m]
        "clutch_power_W": lambda: evaluate(CLUTCH_POWER, v.__getitem__, on="casadi"),
        "torque_error_sq": lambda: (v["shaft_c2L.tau"] - v["dyno.tau"] * -1.0) ** 2,
    }
    f = exprs.get(name)
    return f() if f else None


_VARS = {}


def bind_signals(sim):
    """Make :func:`signal` use the variables of ``sim``'s model."""
    _VARS.clear()
    _VARS.update({v.full_name: v.sym for v in sim.flat.variables})
    return signal


def sensitivity(name, sim, outputs, wrt, sets=None, mode="forward", fallback=True,
                check_steps=True, t_end=None):
    """Exact derivatives of scenario outputs (spec strings such as ``output_speed_rpm@6.0`` or
    Functionals) w.r.t. the parameters ``wrt`` (model parameter names), including the
    dependence of the steady start on them: ``(derivatives, results)``. ``fallback`` and
    ``check_steps``: see :meth:`gearlib.sensitivity.Sensitivity.run`."""
    sens, res = sensitivity_analysis(name, sim, outputs, wrt, sets, t_end=t_end)
    return sens.run(mode, fallback, check_steps), res


def sensitivity_analysis(name, sim, outputs, wrt, sets=None, t_end=None):
    """The :class:`gearlib.sensitivity.Sensitivity` of a taped scenario run, with the steady
    start's Jacobian, before it is run: ``(Sensitivity, results)``."""
    res = run(name, sim, sets, t_end=t_end, tape=True)
    return analysis_of(sim, res, outputs, wrt), res


def analysis_of(sim, res, outputs, wrt):
    """The :class:`gearlib.sensitivity.Sensitivity` of ``res``, a scenario run made with
    ``tape=True``, including the dependence of its steady start on ``wrt``."""
    from gearlib.sensitivity import Functional, Sensitivity, parse
    from gearlib.steady import steady_state_jacobian
    smode, ss, params = res.start
    J0 = steady_state_jacobian(sim, smode, 0.0, ss, params, wrt)
    outs = [o if isinstance(o, Functional) else parse(o) for o in outputs]
    return Sensitivity(sim, res, outs, wrt, signals=bind_signals(sim), x0_jacobian=J0)


def paper_mode(low, high):
    """Paper's mode I-IV (Eq. 19) as 1-4 from the clutch mode codes."""
    low_locked = np.asarray(low) == STUCK
    high_locked = np.asarray(high) == STUCK
    return np.where(low_locked & high_locked, 4,
                    np.where(low_locked, 2, np.where(high_locked, 3, 1)))


def attach_signals(res):
    res.add_signal("v_clutch_low_V", res["coil_supply_low.v"], "V", "low-speed clutch coil voltage")
    res.add_signal("v_clutch_high_V", res["coil_supply_high.v"], "V", "high-speed clutch coil voltage")
    res.add_signal("output_speed_rpm", -res["load.w"] * RPM, "rpm",
                   "output (dynamometer) speed, positive in the driving direction")
    res.add_signal("output_torque_lbin", res["shaft_c2L.tau"] * LBIN, "lb.in",
                   "output shaft (torque meter) torque, positive driving the dynamometer")
    res.add_signal("motor_current_A", res["motor1.inductor.i"], "A", "armature current per motor")
    res.add_signal("motor_speed_rpm", res["motor1.rotor.w"] * RPM, "rpm", "motor speed")
    res.add_signal("paper_mode", paper_mode(res["clutch_low.mode"], res["clutch_high.mode"]), "",
                   "the paper's mode (Eq. 19): 1 = I both clutches slipping, 2 = II low locked, "
                   "3 = III high locked, 4 = IV both locked")
    res.add_signal("motor_voltage_V", res["pid1.y"], "V", "armature voltage command of each "
                   "motor (the speed PID's output)")
    res.add_signal("clutch_power_W", res[CLUTCH_POWER], "W",
                   "heat flow of both clutch packs (friction torque times slip speed)")
    return res


COLUMNS = ["v_clutch_low_V", "v_clutch_high_V", "output_speed_rpm", "output_torque_lbin",
           "motor_current_A", "motor_speed_rpm", "paper_mode", "motor_voltage_V"]
EXTRA = ["clutch_low.mode", "clutch_high.mode", "clutch_low.w_rel",
         "clutch_high.w_rel", "clutch_low.tau", "clutch_high.tau", "clutch_low.fn",
         "clutch_high.fn", "coil_low.i", "coil_high.i", "dyno.tau", "load.w", "bull.w"]


def columns(res):
    """The CSV columns of a scenario run: the paper's signals, then the model's."""
    return COLUMNS + EXTRA


def figure(res, path, title=None):
    """Figure laid out like the paper's Figs. 9/10: clutch voltages, output speed and torque,
    motor current and speed against time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    panels = [("v_clutch_low_V", "(a) low-speed clutch voltage [V]"),
              ("v_clutch_high_V", "(b) high-speed clutch voltage [V]"),
              ("output_speed_rpm", "(c) output speed [rpm]"),
              ("output_torque_lbin", "(d) output torque [lb-in]"),
              ("motor_current_A", "(e) motor current [A]"),
              ("motor_speed_rpm", "(f) motor speed [rpm]")]
    from gearlib.plotting import draw, mark_events
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True, layout="constrained")
    for ax, (sig, label) in zip(axes.ravel(), panels, strict=True):
        draw(ax, res.time, res[sig], lw=1.0)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    mark_events(list(axes.ravel()), res.events, res.mode_label)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

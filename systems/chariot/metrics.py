"""Shift metrics of the Chariot scenarios, defined precisely so that the paper's descriptions
("responds at about 3.8 s", "settles at about 5.5 s", ...) can be compared with numbers.

All functions take sample times ``t`` [s] and a signal ``y`` (any unit) as arrays; at an event the
time appears twice (values before and after), which the definitions tolerate. Bands are relative
to the reference value's magnitude. ``None`` means the condition never occurs.

- :func:`response_time`: first time at or after ``t_from`` at which ``|y - y_ref| > band |y_ref|``,
  ``y_ref = y(t_from)`` (default band 1 %); ``direction=+1/-1`` counts only departures upward or
  downward (e.g. "starts rising").
- :func:`settling_time`: last entry into the band ``|y - y_final| <= band |y_final|`` (default
  2 %), i.e. the first sample after the last one outside the band; ``y_final`` defaults to the
  last sample.
- :func:`overshoot`: largest excursion beyond ``y_final`` in the direction of the change, as a
  fraction of the step ``|y_final - y_initial|`` (0 if the signal never passes ``y_final``).
- :func:`extremum`: (time, value) of the minimum or maximum in a window.
- :func:`first_crossing`: first time ``y`` crosses a level in a window (e.g. torque sign change).

:func:`shift_metrics` computes the table of ``docs/validation.md`` from scenario results (the
signals of :func:`gearlib.systems.chariot.scenarios.attach_signals`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["response_time", "settling_time", "overshoot", "extremum", "first_crossing",
           "shift_metrics", "METRICS"]


def _arrays(t, y):
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or not len(t):
        raise ValueError(f"t and y must be 1-D arrays of equal length, got {t.shape} and {y.shape}")
    return t, y


def _value_at(t, y, t0):
    """y at t0 (linear interpolation; at a repeated time, the value after)."""
    k = int(np.searchsorted(t, t0, side="right"))
    if k <= 0:
        return float(y[0])
    if k >= len(t):
        return float(y[-1])
    if t[k] == t[k - 1]:
        return float(y[k])
    return float(y[k - 1] + (y[k] - y[k - 1]) * (t0 - t[k - 1]) / (t[k] - t[k - 1]))


def response_time(t, y, t_from=None, band=0.01, reference=None, direction=0):
    """First time >= ``t_from`` at which y leaves the band ``band |y_ref|`` around ``y_ref``.

    ``y_ref`` = ``reference`` or ``y(t_from)`` (``t_from`` default: the first sample);
    ``direction`` +1: only ``y - y_ref > band |y_ref|`` counts, -1: only below, 0: either.
    Returns the interpolated crossing time of the band edge [s] or None."""
    t, y = _arrays(t, y)
    t0 = float(t[0]) if t_from is None else float(t_from)
    ref = _value_at(t, y, t0) if reference is None else float(reference)
    tol = band * abs(ref)
    sel = t >= t0
    ts, d = t[sel], y[sel] - ref
    if direction > 0:
        out = d > tol
    elif direction < 0:
        out = d < -tol
    else:
        out = np.abs(d) > tol
    if not np.any(out):
        return None
    k = int(np.argmax(out))
    if k == 0:
        return float(ts[0])
    a, b = abs(d[k - 1]), abs(d[k])
    if b == a:
        return float(ts[k])
    return float(ts[k - 1] + (ts[k] - ts[k - 1]) * (tol - a) / (b - a))


def settling_time(t, y, band=0.02, final=None, t_from=None):
    """Last entry into the band ``|y - y_final| <= band |y_final|`` [s] (None if the last sample is
    outside). ``final`` default: the last sample; only samples at or after ``t_from`` count (the
    start time is returned if y never leaves the band after it)."""
    t, y = _arrays(t, y)
    yf = float(y[-1]) if final is None else float(final)
    tol = band * abs(yf)
    sel = np.ones(len(t), bool) if t_from is None else t >= float(t_from)
    ts, d = t[sel], np.abs(y[sel] - yf)
    outside = d > tol
    if outside[-1]:
        return None
    if not np.any(outside):
        return float(ts[0])
    k = len(ts) - 1 - int(np.argmax(outside[::-1]))      # last sample outside
    a, b = d[k], d[k + 1]
    if a == b:
        return float(ts[k + 1])
    return float(ts[k] + (ts[k + 1] - ts[k]) * (a - tol) / (a - b))


def overshoot(t, y, initial=None, final=None, t_from=None):
    """Largest excursion past ``final`` in the direction of ``final - initial``, divided by
    ``|final - initial|`` (``initial`` default: y(t_from) or the first sample; ``final``: the
    last sample)."""
    t, y = _arrays(t, y)
    t0 = float(t[0]) if t_from is None else float(t_from)
    y0 = _value_at(t, y, t0) if initial is None else float(initial)
    yf = float(y[-1]) if final is None else float(final)
    step = yf - y0
    if step == 0:
        raise ValueError("overshoot: initial and final values are equal")
    past = (y[t >= t0] - yf) * np.sign(step)
    return float(max(0.0, np.max(past)) / abs(step))


def extremum(t, y, t0=None, t1=None, kind="min"):
    """(time [s], value) of the minimum (``kind="min"``) or maximum of y on [t0, t1]."""
    t, y = _arrays(t, y)
    sel = (t >= (t[0] if t0 is None else t0)) & (t <= (t[-1] if t1 is None else t1))
    if not np.any(sel):
        raise ValueError(f"extremum: no samples in [{t0}, {t1}]")
    ts, ys = t[sel], y[sel]
    k = int(np.argmin(ys) if kind == "min" else np.argmax(ys))
    return float(ts[k]), float(ys[k])


def first_crossing(t, y, level=0.0, t0=None, t1=None):
    """First time on [t0, t1] at which y passes ``level`` (either direction), interpolated [s]."""
    t, y = _arrays(t, y)
    sel = (t >= (t[0] if t0 is None else t0)) & (t <= (t[-1] if t1 is None else t1))
    ts, d = t[sel], y[sel] - level
    s = np.sign(d)
    change = np.nonzero(s[1:] * s[:-1] < 0)[0]
    if not len(change):
        return None
    k = int(change[0])
    if d[k + 1] == d[k]:
        return float(ts[k + 1])
    return float(ts[k] + (ts[k + 1] - ts[k]) * d[k] / (d[k] - d[k + 1]))


#: metric name -> (description, unit) of :func:`shift_metrics`
METRICS = {
    "output_responds_s": ("output speed leaves the 1 % band around its value at t_shift", "s"),
    "output_moves_to_new_gear_s": ("output speed first passes 1 % beyond its t_shift value "
                                   "towards the new gear", "s"),
    "output_settles_s": ("output speed enters the 2 % band around the new-gear kinematic speed "
                         "for the last time", "s"),
    "output_within_10pct_s": ("output speed enters the 10 % band around the new-gear kinematic "
                              "speed for the last time", "s"),
    "output_overshoot_pct": ("largest output-speed excursion past the new-gear kinematic speed, "
                             "% of the speed step", "%"),
    "output_dip_rpm": ("largest output-speed excursion from its t_shift value opposite to the "
                       "direction of the shift (before it moves to the new gear)", "rpm"),
    "current_responds_s": ("motor current leaves the 1 % band around its value at t_shift", "s"),
    "current_rises_10pct_s": ("motor current first differs from its t_shift value by 10 % of its "
                              "total change (t_shift to the end)", "s"),
    "current_min_A": ("minimum motor current during [t_shift, t_shift + 2 s]", "A"),
    "current_min_time_s": ("time of that minimum", "s"),
    "current_max_A": ("maximum motor current during [t_shift, t_shift + 2 s]", "A"),
    "torque_min_lbin": ("minimum output torque during [t_shift, t_shift + 2 s]", "lb.in"),
    "torque_max_lbin": ("maximum output torque during [t_shift, t_shift + 2 s]", "lb.in"),
    "torque_sign_change_s": ("first time the output torque changes sign after t_shift", "s"),
    "motor_speed_min_rpm": ("minimum motor speed after t_shift", "rpm"),
    "motor_speed_max_rpm": ("maximum motor speed after t_shift", "rpm"),
    "motor_speed_settles_s": ("motor speed enters the 1 % band around the set point for the "
                              "last time", "s"),
    "lock_s": ("instant the on-coming clutch locks for the last time (end of the shift)", "s"),
    "n_switches": ("number of clutch mode switches", "1"),
}


def shift_metrics(res, scenario, t_shift=3.0, target_speed_rpm=None, set_point_rpm=800.0):
    """The metrics of :data:`METRICS` for a scenario result (``scenario``: "upshift" or
    "downshift"); ``target_speed_rpm``: the new gear's kinematic output speed (default: the
    tooth-count ratio times ``set_point_rpm``)."""
    from .parameters import chariot_parameters
    t = res.time
    w = res["output_speed_rpm"]
    cur = res["motor_current_A"]
    tq = res["output_torque_lbin"]
    wm = res["motor_speed_rpm"]
    if target_speed_rpm is None:
        p = chariot_parameters()
        ratio = p["n12"] if scenario == "upshift" else p["n12"] * p["n34"] * p["n56"]
        target_speed_rpm = ratio * set_point_rpm
    up = 1 if scenario == "upshift" else -1
    w0 = _value_at(t, w, t_shift)
    after = t >= t_shift
    window = (t_shift, t_shift + 2.0)
    towards = (w[after] - w0) * up
    out = {
        "output_responds_s": response_time(t, w, t_shift, 0.01),
        "output_moves_to_new_gear_s": response_time(t, w, t_shift, 0.01, direction=up),
        "output_settles_s": settling_time(t, w, 0.02, target_speed_rpm, t_from=t_shift),
        "output_within_10pct_s": settling_time(t, w, 0.10, target_speed_rpm, t_from=t_shift),
        "output_overshoot_pct": 100.0 * overshoot(t, w, w0, target_speed_rpm, t_from=t_shift),
        "output_dip_rpm": float(max(0.0, -np.min(towards))),
        "current_responds_s": response_time(t, cur, t_shift, 0.01),
        "current_rises_10pct_s": response_time(
            t, cur, t_shift, 0.1 * abs(cur[-1] - _value_at(t, cur, t_shift))
            / abs(_value_at(t, cur, t_shift))),
        "torque_sign_change_s": first_crossing(t, tq, 0.0, t_shift, None),
        "motor_speed_min_rpm": extremum(t, wm, t_shift, None, "min")[1],
        "motor_speed_max_rpm": extremum(t, wm, t_shift, None, "max")[1],
        "motor_speed_settles_s": settling_time(t, wm, 0.01, set_point_rpm, t_from=t_shift),
        "n_switches": len(res.events),
    }
    out["current_min_time_s"], out["current_min_A"] = extremum(t, cur, *window, "min")
    out["current_max_A"] = extremum(t, cur, *window, "max")[1]
    out["torque_min_lbin"] = extremum(t, tq, *window, "min")[1]
    out["torque_max_lbin"] = extremum(t, tq, *window, "max")[1]
    oncoming = "clutch_high" if scenario == "upshift" else "clutch_low"
    locks = [e.time for e in res.events if e.component == oncoming and e.to_mode == 0]
    out["lock_s"] = float(locks[-1]) if locks else None
    return out

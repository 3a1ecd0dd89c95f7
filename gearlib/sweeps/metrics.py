"""What a sweep measures in each run: the system's named metrics and outputs in the grammar of
``gearlib sensitivity --of`` (:func:`gearlib.sensitivity.parse`), evaluated on a run's samples.

On the samples (the run's output grid plus both sides of every event), a functional is: ``at``
the value interpolated at ``t`` (after a switch at an event time); ``integral`` the trapezoidal
integral over ``[a, b]``; ``max``/``min`` the extremum over the samples in ``[a, b]`` and the
interpolated values at its ends; ``crossing`` the first (last) linearly interpolated crossing
of the level; ``event`` the time of the first (last) switch of the element into the mode. With
``--gradients`` a functional's value is the sensitivity analysis' own (an integral by
quadrature, an extremum or crossing refined on the trajectory), beside its exact gradient.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import GearlibError, did_you_mean


@dataclass(frozen=True)
class Wanted:
    """One metric column: ``name``, and the Functional it is (None: a named metric the system
    computes from the samples)."""
    name: str
    functional: object = None
    unit: str = ""
    description: str = ""


def resolve(items, spec, t_end):
    """The metrics of ``items`` (names of ``spec.metrics`` or output specs; default: every
    named metric of the system), their ``{t_end}`` set to the run's end ``t_end``."""
    from ..sensitivity import parse
    if not items:
        if not spec.metrics:
            raise GearlibError(f"{spec.name} has no named metrics: give --metric OUTPUT (e.g. "
                               f"--metric J2.w@1.0, --metric 'int:c.tau*c.w_rel@0:2')")
        items = list(spec.metrics)
    out = []
    for item in items:
        m = spec.metrics.get(item)
        if m is not None:
            f = None
            if m.spec:
                f = dataclasses.replace(parse(m.spec.format(t_end=f"{t_end:.17g}")), label=item)
            out.append(Wanted(item, f, m.unit, m.description))
            continue
        if "@" not in item:
            named = f"; named metrics: {', '.join(spec.metrics)}" if spec.metrics else ""
            raise GearlibError(f"--metric {item!r}: not a named metric of {spec.name}"
                               + did_you_mean(item, spec.metrics) + named
                               + "; or give an output such as NAME@T or max:NAME@A:B")
        out.append(Wanted(item, parse(item), "", "output (gearlib sensitivity --of grammar)"))
    names = [w.name for w in out]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise GearlibError(f"--metric {', '.join(twice)}: given more than once")
    return out


def values(wanted, res, spec, scenario):
    """``{name: value}`` of the metrics on the samples of ``res`` (NaN where a metric does not
    occur, e.g. a crossing that never happens)."""
    table = None
    out = {}
    for w in wanted:
        if w.functional is not None:
            v = evaluate(w.functional, res)
        else:
            if table is None:
                table = spec.metric_values(res, scenario)
            v = table.get(w.name)
        out[w.name] = math.nan if v is None else float(v)
    return out


def evaluate(f, res):
    """The value of the Functional ``f`` on the samples of ``res`` (module docstring), None
    where it does not occur."""
    if f.kind == "event":
        times = [e.time for e in res.events if e.component == f.signal
                 and e.to_mode == f.level and f.a <= e.time <= f.b]
        if not times:
            return None
        return times[0] if f.which == "first" else times[-1]
    t, y = res.time, np.asarray(res[f.signal], dtype=float)
    if f.kind == "at":
        return _at(t, y, f.t)
    a, b = max(f.a, float(t[0])), min(f.b, float(t[-1]))
    if not a <= b:
        raise GearlibError(f"metric {f.name}: the window [{f.a:g}, {f.b:g}] lies outside the "
                           f"run [{t[0]:g}, {t[-1]:g}] s")
    inside = (t > a) & (t < b)
    tw = np.concatenate(([a], t[inside], [b]))
    yw = np.concatenate(([_at(t, y, a)], y[inside], [_at(t, y, b, before=True)]))
    if f.kind == "integral":
        return float(np.sum(0.5 * (yw[1:] + yw[:-1]) * np.diff(tw)))
    if f.kind in ("max", "min"):
        return float(np.max(yw) if f.kind == "max" else np.min(yw))
    return _crossing(tw, yw - float(f.level), f.which)


def _at(t, y, t0, before=False):
    """y at t0, interpolated; at a repeated (event) time the value after the switch (the value
    before it with ``before``)."""
    k = int(np.searchsorted(t, t0, side="left" if before else "right"))
    if before and k < len(t) and t[k] == t0:
        return float(y[k])
    if not before and k > 0 and t[k - 1] == t0:
        return float(y[k - 1])
    if k <= 0 or k >= len(t):
        return float(y[0] if k <= 0 else y[-1])
    return float(y[k - 1] + (y[k] - y[k - 1]) * (t0 - t[k - 1]) / (t[k] - t[k - 1]))


def _crossing(t, d, which):
    s = np.sign(d)
    change = np.nonzero((s[1:] * s[:-1] < 0) | ((s[1:] == 0) & (s[:-1] != 0)))[0]
    if not len(change):
        return None
    k = int(change[0] if which == "first" else change[-1])
    if d[k + 1] == d[k]:
        return float(t[k + 1])
    return float(t[k] + (t[k + 1] - t[k]) * d[k] / (d[k] - d[k + 1]))


def gradient_columns(wanted, inputs):
    """The names of the gradient columns: ``d(metric)/d(input)`` for every metric that is a
    functional."""
    return [f"d({w.name})/d({x})" for w in wanted if w.functional is not None for x in inputs]

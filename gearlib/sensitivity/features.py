"""The times at which the functionals are read, located on the recorded run: the extremum of
a signal in a window (a root of dy/dt, or an end of the window or an event), the crossing of a
level, the switch of a clutch into a mode.
"""
from __future__ import annotations

import math
from itertools import pairwise

import casadi as ca
import numpy as np

from ..errors import GearlibError
from ..errors import did_you_mean as hint


def feature_time(pb, fi):
    """The time a functional is read at: a time, a ``("segment", piece index)`` for an
    event, None for an integral; extrema and crossings are located on the recorded run."""
    if fi.kind == "at":
        return fi.t
    if fi.kind == "integral":
        return None
    if fi.kind == "event":
        names = [el.name for el in pb.sim.modes.elements]
        if fi.signal not in names:
            raise GearlibError(f"{fi.name}: {fi.signal!r} is not a component with modes"
                               + hint(fi.signal, names))
        k = names.index(fi.signal)
        hits = [j for j, s in enumerate(pb.pieces) if s.end[0] in ("event", "breakpoint")
                and s.next_combo is not None and s.combo[k] != s.next_combo[k]
                and s.next_combo[k] == fi.level and fi.a <= s.t1 <= fi.b]
        if not hits:
            raise GearlibError(f"{fi.name}: {fi.signal} does not switch to mode {fi.level} in "
                               f"[{fi.a:g}, {fi.b:g}] s")
        return ("segment", hits[0] if fi.which == "first" else hits[-1])
    y = sampled(pb, fi.signal)
    t = pb.res.time
    sel = (t >= fi.a) & (t <= fi.b)
    idx = np.nonzero(sel)[0]
    if not len(idx):
        raise GearlibError(f"{fi.name}: the window is outside the run")
    if fi.kind in ("max", "min"):
        k = idx[np.argmax(y[idx] if fi.kind == "max" else -y[idx])]
        tw = t[idx]  # between the samples beside the extreme one (events repeat a time)
        before, after = tw[tw < t[k]], tw[tw > t[k]]
        bracket = (before[-1] if len(before) else t[k], after[0] if len(after) else t[k])
        return refine(pb, fi, t[k], extremum=True, bracket=bracket)
    lev = float(fi.level)
    d = y[idx] - lev
    ch = np.nonzero(((d[:-1] < 0) & (d[1:] >= 0)) | ((d[:-1] > 0) & (d[1:] <= 0)))[0]
    if not len(ch):
        raise GearlibError(f"{fi.name}: {fi.signal} does not cross {lev:g} in "
                           f"[{fi.a:g}, {fi.b:g}] s")
    j = idx[ch[0] if fi.which == "first" else ch[-1]]
    return refine(pb, fi, 0.5 * (t[j] + t[j + 1]), extremum=False,
                  bracket=(t[j], t[j + 1]))

def on_switch(pb, t):
    """Whether ``t`` is the time of an event or breakpoint of the recorded run."""
    segs = pb.tape.segments
    return any(b.t0 == t and a.end[0] in ("event", "breakpoint") for a, b in pairwise(segs))

def sampled(pb, name):
    """The signal ``name`` on the recorded samples (one evaluation per signal)."""
    y = pb._samples.get(name)
    if y is None:
        m = pb.sim.modes
        e = ca.SX(pb.sig(name))
        # only the variables it depends on (all 293 of the Chariot's took 20x longer)
        used = [i for i, d in enumerate(ca.which_depends(e, m.var_syms, 1, False)) if d]
        f = ca.Function("y", [m.var_syms[used]], [e])
        V = np.vstack([pb.res[m.var_names[i]] for i in used]) if used else \
            np.zeros((0, len(pb.res.time)))
        y = np.array(f(V), dtype=float).ravel()
        if y.size == 1:  # a constant signal
            y = np.full(len(pb.res.time), float(y[0]))
        pb._samples[name] = y
    return y

def segment_at(pb, t):
    """The recorded (unsplit) segment containing ``t``."""
    segs = pb.tape.segments
    for s in segs:
        if s.t0 <= t < s.t1:
            return s
    return segs[-1]

def state_at(pb, s, t):
    """State of the recorded trajectory at ``t`` inside segment ``s`` (re-integrated)."""
    mp = pb.maps(s.combo)
    if t <= s.t0:
        return np.array(s.x0, float)
    return mp.flow(s.c, s.ts, False, s.x0, np.zeros(mp.nq), s.t0, t - s.t0)[0][:mp.nx]

def refine(pb, fi, t, extremum, bracket):
    """The root of ``dy/dt`` (extremum) or ``y - level`` (crossing) in ``bracket`` (the
    samples around it, clipped to the segment of ``t``): Newton with exact time derivatives
    of the signal, safeguarded by bisection. An extremum without a stationary point of its
    kind in the bracket sits at an end (a window's edge, an event): the better end is taken.

    The state at the bracket's start is integrated once from the segment's start, and each
    step integrates from there over at most two samples, so that every step sees the same
    trajectory. Stops at 1e-13 relative, or where a step no longer halves the last (the noise
    floor)."""
    s = segment_at(pb, t)
    mp = pb.maps(s.combo)
    sig = mp.signal(fi.signal)
    lo, hi = max(bracket[0], s.t0, fi.a), min(bracket[1], s.t1, fi.b)
    xa = state_at(pb, s, lo)

    def h(tt):  # (function whose root is sought, its time derivative, y)
        x = xa if tt == lo else mp.flow(s.c, s.ts, False, xa, np.zeros(mp.nq), lo, tt - lo)[0][:mp.nx]
        y, _, _, _, yd, ydd = (float(np.array(v).ravel()[0]) for v in sig(x, s.c, tt, s.ts))
        return (yd, ydd, y) if extremum else (y - float(fi.level), yd, y)

    if not hi > lo:
        return lo
    ha, hb = h(lo), h(hi)
    if ha[0] == 0.0 or hb[0] == 0.0:
        return lo if ha[0] == 0.0 else hi
    # no root inside, or (extremum) only one of the other kind: the extremum is at an end
    if ha[0] * hb[0] > 0 or (extremum and (ha[0] > 0) != (fi.kind == "max")):
        if extremum:
            better = (ha[2] >= hb[2]) == (fi.kind == "max")
            return lo if better else hi
        return min(max(t, lo), hi)
    a, b = (lo, hi) if ha[0] < 0 else (hi, lo)  # h(a) < 0 < h(b)
    t = min(max(t, lo), hi)
    last = math.inf
    for _ in range(60):
        v, dv, _ = h(t)
        if v == 0.0:
            return t
        if v < 0:
            a = t
        else:
            b = t
        tn = t - v / dv if dv != 0 else math.nan
        if not min(a, b) < tn < max(a, b):  # Newton leaves the bracket: bisect
            tn = 0.5 * (a + b)
        d = abs(tn - t)
        if d <= 1e-13 * max(1.0, abs(t)) or abs(b - a) <= 1e-13 * max(1.0, abs(t)):
            return tn
        if d > 0.5 * last and d < 1e-9 * max(1.0, abs(t)):  # the noise floor
            return t
        t, last = tn, d
    return t

"""The pieces the sweeps integrate: a run's recorded segments cut at the functionals' window
edges and off their ends where a fast unstable transient sits.

A Stribeck breakaway (a slip growing on the falling slope of the friction law) or a lock-up
(a slip running into zero on it) has growth rates of 1e5-1e7 /s, and BDF underestimates the
growth of unstable modes with long steps. The pieces next to such an end are integrated with
short steps (``fine``: at most 1/1000 of the piece per step), graded in length by the
distance from the transient, where the growth rate falls off.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np


@dataclass(frozen=True)
class Piece:
    """One solve of a sweep: ``[t0, t1]`` of the recorded segment that starts at ``seg_t0``.

    ``combo``, ``ts``, the recorded start ``x0`` and constants ``c`` are the segment's; ``end``,
    ``next_combo``, ``next_ts`` and ``captured`` are the segment's for its last piece and
    ``("split", None)``, its own mode, segment time and () for the others; ``x1`` is the
    recorded end state where the piece is a whole segment (else None). ``fine``: integrated
    with short steps; ``restart``: a whole segment, which restarts from its recorded start
    after a breakpoint; ``transient``: its segment holds a fast unstable transient (a growth
    of e or more); ``into_transient``: it ends at an event into a piece with one.
    """
    combo: tuple
    t0: float
    t1: float
    x0: np.ndarray
    c: np.ndarray
    ts: float
    end: tuple
    next_combo: tuple
    next_ts: float
    captured: tuple
    x1: np.ndarray
    seg_t0: float
    fine: bool
    restart: bool
    transient: bool
    into_transient: bool = False


def split(segments, cuts, maps, sim):
    """The pieces of the recorded ``segments``, cut at the times ``cuts`` (window edges) and
    off their ends where a fast unstable transient sits (see the module docstring)."""
    out = []
    for s in segments:
        inner = {t: False for t in cuts if s.t0 < t < s.t1}
        fine_lo, fine_hi, whole_fine, transient = _transient_cuts(s, maps(s.combo), sim, inner)
        bounds = [s.t0] + sorted(inner) + [s.t1]
        for k, (a, b) in enumerate(pairwise(bounds)):
            last = k == len(bounds) - 2
            out.append(Piece(
                s.combo, a, b, s.x0, s.c, s.ts, s.end if last else ("split", None),
                s.next_combo if last else s.combo, s.next_ts if last else s.ts,
                tuple(s.captured) if last else (),
                s.x1 if (last and len(bounds) == 2) else None, s.t0,
                fine=whole_fine or (fine_lo is not None and b <= fine_lo)
                or (fine_hi is not None and a >= fine_hi),
                restart=len(bounds) == 2, transient=transient))
    return [replace(p, into_transient=p.end[0] == "event" and q.transient)
            for p, q in pairwise(out)] + out[-1:]


def _transient_cuts(s, mp, sim, inner):
    """Graded cuts at distances 300/lam, 3000/lam, ... from each end of ``s`` where the mode is
    unstable with growth rate lam (up to a third of the segment; added to ``inner`` as True),
    each piece then taking steps of ~1/1000 of its length: ``(fine_lo, fine_hi, whole_fine,
    transient)``, the fine pieces lying before ``fine_lo`` and after ``fine_hi``, or the whole
    segment being one fine piece."""
    fine_lo = fine_hi = None
    whole_fine = transient = False
    H = s.t1 - s.t0
    for end, x in (("lo", _after_start(s, mp, sim)), ("hi", _before_event(s, mp, sim))):
        if x is None or not len(x):
            continue
        lam = mp.growth_rate(x, s.c, s.t0 if end == "lo" else s.t1, s.ts)
        if not lam > 0:
            continue
        transient = transient or lam * H > 1.0
        for k in range(8):
            d = 300.0 * 10 ** k / lam
            if d >= H / 3:
                if k == 0 and 3000.0 / lam >= H:  # short segment: all of it
                    whole_fine = True
                break
            inner[s.t0 + d if end == "lo" else s.t1 - d] = True
            if end == "lo":
                fine_lo = s.t0 + d
            else:
                fine_hi = s.t1 - d
    return fine_lo, fine_hi, whole_fine, transient


def _after_start(s, mp, sim):
    """The start state of ``s`` nudged off the boundary of the invariants it starts on (a
    sliding element starts at zero slip, where its friction law is continued flat), to read
    the growth rate of a breakaway transient."""
    x = np.array(s.x0, float)
    if mp.inv is None or not len(x):
        return x
    g, gx, _, _ = (np.array(v) for v in mp.inv(x, s.c, s.t0, s.ts))
    g = np.ravel(g)
    tol = sim.event_tol * sim.modes.dae(s.combo).inv_nominal
    for i in np.nonzero(np.abs(g) < 100 * tol)[0]:
        n2 = float(gx[i] @ gx[i])
        if n2 > 0:
            x = x + gx[i] * (100 * tol[i] - g[i]) / n2
    return x


def _before_event(s, mp, sim):
    """The end state of ``s`` stepped back along the trajectory to just inside the mode:
    events are located slightly past the boundary, where a friction law is already continued
    flat, and the growth rate of the transient must be read before it."""
    x = s.x1
    if x is None or s.end[0] != "event" or mp.inv is None:
        return x
    g, gx, _, gt = (np.array(v) for v in mp.inv(x, s.c, s.t1, s.ts))
    i = s.end[1]
    f = np.array(mp.f(x, s.c, s.t1, s.ts)[0]).ravel()
    gdot = float(gx[i] @ f + gt[i, 0])
    if gdot >= 0:
        return x
    tol = sim.event_tol * sim.modes.dae(s.combo).inv_nominal[i]
    back = (abs(float(np.ravel(g)[i])) + 10 * tol) / -gdot
    return x - f * back

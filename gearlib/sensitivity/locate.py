"""Events located on a sweep's own trajectory.

A sweep re-integrates each piece from its start and takes other steps than the recorded run.
Through a Stribeck breakaway or lock-up (growth rates of 1e5-1e7 /s) the two trajectories
part: the re-integrated one can still slip by a few Stribeck velocities at the recorded lock
time, and tangents there belong to another phase of the transient. A piece that ends at an
event is therefore ended where the event's guard is zero on the trajectory just integrated, so
that its state, its tangents and the guard belong together.
"""
from __future__ import annotations

import numpy as np

from ..errors import SimulationError

#: an event that starts a fast unstable transient is located to this fraction of the
#: simulator's event tolerance, in practice to the guard's round-off: a guard's overshoot
#: within the tolerance would start the escape early, and the tangents take that up
SWEEP_EVENT_TOL = 1e-6


def to_event(pb, mp, s, X0, P, xe, A, seeds, pbar, flow_idx, max_steps=None):
    """``(xe, A, P)`` of piece ``s`` (integrated from ``X0`` with ``P`` to ``xe``, tangents
    ``A``) ended where its event's guard is zero: safeguarded Newton in the span ``H`` on
    ``g(x(t0 + H)) = 0``, each new point continued from the nearer bracketing one by a short
    solve of state and tangents together (without tangents, ``A`` None: re-integrated whole,
    as the adjoint's sweep does, by the integrator its backward solves differentiate for the
    constants ``flow_idx``). The event may move into an earlier piece of the segment, not
    before the segment."""
    nc, nx = pb.nc, mp.nx
    i = s.end[1]
    tol = pb.sim.event_tol * pb.sim.modes.dae(s.combo).inv_nominal[i]
    if s.into_transient:
        tol *= SWEEP_EVENT_TOL
    c, t0, H0 = P[:nc], float(P[nc]), float(P[nc + 1])

    def guard(x, H):  # g and dg/dt of the event's invariant (> 0 inside the mode)
        g, gx, _, gt = (np.array(v) for v in mp.inv(x[:nx], c, t0 + H, s.ts))
        f = np.array(mp.f(x[:nx], c, t0 + H, s.ts)[0]).ravel()
        return float(np.ravel(g)[i]), float(gx[i] @ f + gt[i, 0])

    whole = A is None  # no tangents: re-integrated whole, as the adjoint sweep does

    def advance(base, H):  # state (and tangents) at t0 + H, continuing from ``base``
        Hb, xb, Ab = base
        if whole:
            return mp.flow(c, s.ts, s.fine, X0[:nx], X0[nx:-1], t0, H, flow_idx)[0], None
        return mp.tangent_flow(False, np.concatenate([xb[:-1], [0.0]]),
                               np.concatenate([c, [t0 + Hb, H - Hb, s.ts]]), Ab, seeds[1],
                               pbar, max_steps)

    # safeguarded Newton in H: a point is (H, x, tangents, g, dg/dt); lo has g > 0, hi g < 0,
    # and each new point is continued from the nearer of the two
    pt = (H0, xe, A, *guard(xe, H0))
    g0 = pt[3]
    lo, hi = (pt, None) if g0 > 0 else (None, pt)
    for _ in range(60):
        H, xe, A, g, gd = pt
        if abs(g) <= tol:
            break
        Hn = _next_span(lo, hi, H, t0)
        if Hn is None:
            break
        # the event may move into an earlier piece of the segment (H < 0: integrated
        # backward along the same mode), not before the segment
        if not t0 + Hn > s.seg_t0:
            raise SimulationError(
                f"the re-integrated segment [{s.seg_t0:.9g}, {s.t1:.9g}] s, mode "
                f"{pb.sim.modes.describe(s.combo)}, meets its event before it starts (guard "
                f"{g0:.3g} at the recorded event time): the re-integration does not follow "
                f"the recorded switching; try a tighter rtol", time=t0,
                mode=pb.sim.modes.describe(s.combo))
        base = min((p for p in (lo, hi) if p is not None), key=lambda p: abs(p[0] - Hn))
        xn, An = advance(base[:3], Hn)
        pt = (Hn, xn, An, *guard(xn, Hn))
        if pt[3] > 0:
            lo = pt
        else:
            hi = pt
    H, xe, A = pt[:3]
    P = P.copy()
    P[nc + 1] = H
    return xe, A, P


def _next_span(lo, hi, H, t0):
    """The next Newton point between the bracketing points ``lo`` (g > 0) and ``hi`` (g < 0),
    each ``(H, x, tangents, g, dg/dt)``, from the one nearer the root (bisection where Newton
    leaves the bracket); None where the event time is resolved to round-off or the guard
    moves away from the event (no root along this way)."""
    eps = 4 * np.finfo(float).eps * max(1.0, abs(t0 + H))
    if lo is not None and hi is not None:
        if hi[0] - lo[0] <= eps:
            return None
        near = min((lo, hi), key=lambda p: abs(p[3]))
        Hn = near[0] - near[3] / near[4] if near[4] < 0 else None
        if Hn is None or not lo[0] < Hn < hi[0]:
            Hn = 0.5 * (lo[0] + hi[0])
    else:
        near = lo or hi
        if not near[4] < 0:
            return None
        Hn = near[0] - near[3] / near[4]
    return None if abs(Hn - H) <= eps else Hn

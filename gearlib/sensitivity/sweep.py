"""The forward sweep: the pieces of a run integrated in order, with the primal quantities the
reverse sweep needs and, with tangents, the forward derivatives of the functionals.

Tangents and their jumps across events are those of :mod:`gearlib.sensitivity.chain`. With
``located`` (with tangents, and in the adjoint's sweep), a piece that ends at an event is
integrated to where its guard is zero on its own trajectory (:func:`locate.to_event`), and the
next piece starts from the transition there, at that time, not from the recorded state at the
recorded event time: the two can be ``g / (dg/dt)`` apart where an engagement is flat, and
tangents carried to the recorded point as if they belonged to it are off by as much. Only after
a breakpoint (a fixed time) does a whole segment restart from its recorded start, and without
``located`` every whole segment does. Forward tangents through fast unstable transients are
checked by other integrations (:mod:`gearlib.sensitivity.checks`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError
from . import chain, checks, composite
from .locate import to_event
from .problem import IntegrationFailure


@dataclass(frozen=True)
class SweepResult:
    """A forward sweep's outcome: the ``nodes`` of the pieces it integrated, the functionals'
    ``values`` and forward derivatives ``D`` (zero without tangents); ``start``: the tangents
    at the run's start, ``(-1, S, dC, D, None, None)``; ``prefix``: with ``forward_until``, the
    tangents after that piece's transition, ``(index, S, dC, D, twin, moved)``; ``failed``: the
    index of a composite piece the adjoint cannot transpose (the sweep stopped there)."""
    nodes: list
    values: np.ndarray
    D: np.ndarray
    start: tuple
    prefix: tuple = None
    failed: int = None


@dataclass
class _Carry:
    """What the sweep carries from one piece to the next: state ``x``, quadratures ``q``,
    constants ``c`` and the time ``t`` the next piece starts at; tangents ``S`` (of ``[x; q]``)
    and ``dC`` in ``n`` columns of magnitudes ``pbar``; the derivatives ``D`` so far;
    ``twin``: ``(columns, time, mode)`` once two tangent sets are carried; ``moved``: d (time
    of the switch that starts the piece) / d columns; ``after_event``."""
    x: np.ndarray
    q: np.ndarray
    c: np.ndarray
    t: float
    S: np.ndarray
    dC: np.ndarray
    n: int
    pbar: np.ndarray
    D: np.ndarray
    twin: tuple = None
    moved: np.ndarray = None
    after_event: bool = False

    def seeds(self):
        n = self.n
        return np.vstack([self.S, np.zeros((1, n))]), np.vstack([self.dC, np.zeros((3, n))])

    def twin_from(self, A, A2, t0, mode):
        """Carry a second tangent set ``A2`` beside ``A`` from here: ``n`` columns more."""
        self.twin = (self.n, t0, mode)
        self.dC = np.hstack([self.dC, self.dC])
        self.D = np.hstack([self.D, self.D])
        self.pbar = np.concatenate([self.pbar, self.pbar])
        self.n *= 2
        self.S = np.hstack([self.S, self.S])
        return np.hstack([A, A2])


class ForwardSweep:
    """One forward sweep over the pieces of ``pb`` (a :class:`Problem`).

    ``tangents``: forward derivatives (one column per wrt parameter, or one along
    ``direction``); ``flow_idx``: the adjoint's sweep, whose solves are those its backward
    solves differentiate for these constants; ``forward_until``: (adjoint) forward tangents
    through that piece and its transition, then the adjoint's primal; ``check_steps``: the
    step checks; ``counts``: ``(composite statistics, step-check counts)``, incremented."""

    def __init__(self, pb, *, tangents, located, check_steps, counts, flow_idx=None,
                 forward_until=None, direction=None):
        self.pb = pb
        self.wanted, self.located, self.check_steps = tangents, located, check_steps
        self.counts, self.flow_idx, self.until = counts, flow_idx, forward_until
        self.direction = direction
        self.where = None  # the piece being integrated

    def run(self) -> SweepResult:
        try:
            return self._run()
        except RuntimeError as exc:  # an IDAS failure inside CasADi
            raise IntegrationFailure(exc, self.where) from None

    def _run(self):
        pb = self.pb
        cur = self._initial()
        values = np.zeros(len(pb.f))
        start = (-1, cur.S.copy(), cur.dC.copy(), cur.D.copy(), None, None)
        nodes, prefix = [], None
        for si, s in enumerate(pb.pieces):
            if s.t0 > pb.t_last:
                break  # no output depends on the rest of the run
            self.where = s
            in_prefix = self.flow_idx is not None and self.until is not None and si <= self.until
            tangents = self.wanted or in_prefix
            node = chain.Node(s, pb.maps(s.combo), None)
            nodes.append(node)
            r = self._integrate(si, s, node, nodes, cur, tangents, in_prefix)
            if r is None:
                return SweepResult(nodes, values, cur.D, start, failed=si)
            A = self._read(si, s, node, cur, values, tangents, *r)
            if s.next_combo is None or si == len(pb.pieces) - 1 or s.t1 >= pb.t_last:
                break
            self._transition(s, node, cur, A, tangents)
            if in_prefix and si == self.until:
                prefix = (si, cur.S, cur.dC, cur.D.copy(), cur.twin, cur.moved)
        D = cur.D
        if cur.twin is not None and prefix is None:
            D = checks.twin_check(D, cur.twin, pb.f, pb.wrt, stacklevel=7)
        return SweepResult(nodes, values, D, start, prefix)

    def _initial(self):
        """The carry at the run's start: the recorded start, unit tangents of the wrt
        parameters (or one along ``direction``, held to the sum of its parts' tolerances)."""
        pb = self.pb
        first = pb.pieces[0]
        mp = pb.maps(first.combo)
        n, nq = len(pb.iw), mp.nq
        dC = np.zeros((pb.nc, n))
        for j, i in enumerate(pb.iw):
            dC[i, j] = 1.0
        S = np.zeros((mp.nx + nq, n))
        S[:mp.nx] = pb.x0_jacobian if pb.x0_jacobian is not None else pb.start_jacobian(first)
        pbar = pb.pbar
        if self.direction is not None:
            d = self.direction
            S, dC, n = S @ d[:, None], dC @ d[:, None], 1
            pbar = np.array([1.0 / np.sum(np.abs(d) / pbar)])
        return _Carry(np.array(first.x0, float), np.zeros(nq), np.array(first.c, float), first.t0,
                      S, dC, n, pbar, np.zeros((len(pb.f), n)))

    def _integrate(self, si, s, node, nodes, cur, tangents, in_prefix):
        """Integrate piece ``s`` from the carry (or its recorded start): ``(X0, P, xe, A)``
        with ``A`` the end tangents (None without), or None where a composite piece cannot be
        transposed."""
        pb = self.pb
        mp = node.maps
        if s.restart and not (self.located and cur.after_event):  # from the recorded start
            cur.x, cur.c, cur.t = np.array(s.x0, float), np.array(s.c, float), s.t0
        node.c = cur.c
        X0 = np.concatenate([cur.x, cur.q, [0.0]])
        P = np.concatenate([cur.c, [cur.t, s.t1 - cur.t, s.ts]])
        seeds = cur.seeds() if tangents else None
        prev = nodes[-2] if si > 0 else None
        if (self.flow_idx is not None and not in_prefix and prev is not None and s.transient
                and s.fine and ((s.t0 == s.seg_t0 and prev.kind == "event") or s.end[0] == "event")
                and prev.trans is not None and not pb.probes(s)
                and not (self.until is not None and si - 1 <= self.until)):
            comp = composite.seeds(pb, prev, mp.nq, self.flow_idx)
            r = composite.flow(pb, mp, s, X0, P, comp, self.located, self.flow_idx, self.counts,
                               self.check_steps and prev.seg.into_transient)
            if r is None:
                return None
            xe, A, P = r
            node.comp = (A, comp[2])
            return X0, P, xe, None
        if tangents:
            xe, A = mp.tangent_flow(s.fine, X0, P, *seeds, cur.pbar)
            if (cur.twin is None and self.check_steps and prev is not None and s.fine
                    and prev.seg.into_transient and s.end[0] != "event"):
                xe, A, A2 = checks.step_check(mp, X0, P, seeds, cur.pbar, xe, A, self.counts[1])
                if A2 is not None:  # carry both on
                    A = cur.twin_from(A, A2, s.t0, pb.sim.modes.describe(s.combo))
                    seeds = cur.seeds()
        elif mp.nq == 0 and s.x1 is not None and not self.located:
            xe, A = np.concatenate([s.x1, [0.0]]), None
        else:
            xe, A = mp.flow(cur.c, s.ts, s.fine, cur.x, cur.q, cur.t, s.t1 - cur.t,
                            self.flow_idx)[0], None
        if self.located and s.end[0] == "event":
            xe, A, P = to_event(pb, mp, s, X0, P, xe, A, seeds, cur.pbar, self.flow_idx)
        return X0, P, xe, A

    def _read(self, si, s, node, cur, values, tangents, X0, P, xe, A):
        """The outputs read in piece ``s`` and how it ends; returns the end tangents (without
        the clock's row)."""
        node.X0, node.P, node.out, node.x_end = X0, P, {"xf": xe, "fine": s.fine}, xe
        A = A[:-1] if tangents else None
        for k, sign, t in self.pb.probes(s):
            self._probe(s, node, cur, values, tangents, A, k, sign, t)
        self._end(si, s, node, cur, values, tangents, A)
        return A

    def _probe(self, s, node, cur, values, tangents, A, k, sign, t):
        """Functional ``k`` read at ``t`` in piece ``s`` (``sign``: -1 for an integral's
        start)."""
        pb, mp, c = self.pb, node.maps, cur.c
        fi = pb.f[k]
        X0, P, xe = node.X0, node.P, node.x_end
        if t == s.t1:  # at the end of the piece: the piece's own flow
            xo, X0o, Po, outo, Ao = xe, X0, P, node.out, A
        elif t == s.t0:  # at its start: no flow at all
            xo, X0o, Po, outo, Ao = np.concatenate([X0[:-1], [0.0]]), None, None, None, cur.S
        else:
            Po = np.concatenate([c, [cur.t, t - cur.t, s.ts]])
            X0o, outo = X0.copy(), {"fine": s.fine}
            if tangents:
                xo, Ao = mp.tangent_flow(s.fine, X0, Po, *cur.seeds(), cur.pbar)
                Ao = Ao[:-1]
            else:
                xo = mp.flow(c, s.ts, s.fine, cur.x, cur.q, cur.t, t - cur.t, self.flow_idx)[0]
            outo["xf"] = xo
        node.probes.append((k, sign, t, X0o, Po, outo, xo))
        values[k] += sign * pb.output_value(fi, mp, c, s.ts, xo, t)
        if tangents:
            w, wc = pb.output_row(fi, mp, c, s.ts, xo, t)
            cur.D[k] += sign * (w @ Ao + wc @ cur.dC)
            if X0o is None and k in pb.kinks and cur.moved is not None:
                # an extremum on a switch: y(t_s(p)), the switch's time moving too
                cur.D[k] += sign * pb.rate(fi, mp, c, s.ts, xo, t) * np.tile(
                    cur.moved, cur.n // len(cur.moved))

    def _end(self, si, s, node, cur, values, tangents, A):
        """How piece ``s`` ends (``node.kind``, ``node.ginfo``), the functionals that are its
        event's time, and the end time's tangent ``node.dte``."""
        pb, mp, c = self.pb, node.maps, cur.c
        nq = mp.nq
        x_end, t_end = node.x_end[:mp.nx], cur.t + node.P[pb.nc + 1]
        fe, qe = (np.array(v).ravel() for v in mp.f(x_end, c, t_end, s.ts))
        node.f_end = np.concatenate([fe, qe])
        if s.end[0] == "event":
            g, gx, gc, gt = (np.array(v) for v in mp.inv(x_end, c, t_end, s.ts))
            i = s.end[1]
            gdot = float(gx[i] @ fe + gt[i, 0])
            if gdot == 0.0:
                raise SimulationError(f"the event at t = {s.t1:.9g} s is tangential (dg/dt = "
                                      f"0): its time is not differentiable", time=s.t1)
            node.kind, node.ginfo = "event", (np.concatenate([gx[i], np.zeros(nq)]), gc[i], gdot)
            node.g_end = float(np.ravel(g)[i])  # the guard's overshoot at the located point
        elif s.end[0] == "breakpoint":
            node.kind, node.ginfo = "breakpoint", pb.breakpoint_row(s)
        else:
            node.kind = s.end[0]
        events = pb.event_functionals(si)
        for k in events:
            values[k] = s.t1
        if not tangents:
            return
        node.dte = chain.dte(node, A, cur.dC)
        for k in events:
            cur.D[k] = node.dte
        if node.kind in ("event", "breakpoint"):
            for k, sign, t, X0o, _, _, xo in node.probes:
                if k in pb.kinks and X0o is node.X0:  # read at the end, on the switch
                    cur.D[k] += sign * pb.rate(pb.f[k], mp, c, s.ts, xo, t) * node.dte

    def _transition(self, s, node, cur, A, tangents):
        """Into the next piece: the transition's Jacobians (``node.trans``), the new state and
        constants, and with tangents their jump."""
        pb, mp, c = self.pb, node.maps, cur.c
        nq = mp.nq
        x_end, t_end = node.x_end[:mp.nx], cur.t + node.P[pb.nc + 1]
        nmp = pb.maps(s.next_combo)
        Vv, Vx, Vc, Vt = (np.array(v) for v in mp.V(x_end, c, t_end, s.next_ts))
        Vv, Vt = Vv.ravel(), Vt.ravel()
        sel = pb.sim.modes.index_of_states(nmp.dae)
        c_new = np.array(c, float)
        if s.captured:
            hv = pb.sim.modes.hold_values(Vv, pb.tape.pv)
            for kk in s.captured:
                sl = pb.sim.modes.hold_slices[kk]
                c_new[sl] = hv[sl.start - pb.np:sl.stop - pb.np]
        x_new = Vv[sel]
        fp, qp = (np.array(v).ravel() for v in nmp.f(x_new, c_new, t_end, s.next_ts))
        f_minus, f_plus = node.f_end, np.concatenate([fp, qp])
        if tangents and s.into_transient:
            # into a fast unstable transient: f- and f+ at the crossing itself, g / (dg/dt)
            # before the located point: at a Stribeck breakaway the new slip's initial
            # acceleration is proportional to the guard's overshoot, which the escape amplifies
            past = node.g_end / node.ginfo[2]
            f_minus = f_minus - past * np.array(mp.fdot(x_end, c, t_end, s.ts)).ravel()
            f_plus = f_plus - past * np.array(nmp.fdot(x_new, c_new, t_end, s.next_ts)).ravel()
        node.trans = (Vx, Vc, Vt, f_minus, f_plus, Vv, sel)
        if tangents:
            cur.S, cur.dC = chain.jump(pb, node, A, cur.dC, node.dte)
            cur.moved = node.dte if node.kind in ("event", "breakpoint") else None
        cur.x, cur.q, cur.c, cur.t = x_new, node.x_end[mp.nx:mp.nx + nq], c_new, t_end
        cur.after_event = s.end[0] == "event"

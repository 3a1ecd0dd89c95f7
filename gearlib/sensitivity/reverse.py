"""The reverse sweep: the gradient of one functional as the transpose of the forward sweep,
piece by piece backwards, with one adjoint IDAS solve per piece (and per output read in it).

A composite piece's forward Jacobian stands for its solve and the transition before it
(:mod:`gearlib.sensitivity.composite`). The sweep ends on the forward tangents at the run's
start, or on those after the adjoint's forward prefix where it has one.
"""
from __future__ import annotations

import numpy as np

from .problem import IntegrationFailure


def gradient(pb, sweep, k, flow_idx):
    """d functional ``k`` / d wrt from the forward sweep ``sweep`` (a :class:`SweepResult` of
    the adjoint's primal, whose solves are those of the constants ``flow_idx``)."""
    nodes = sweep.nodes
    nc = pb.nc
    Sn = None  # cotangent of the next piece's start tangents
    Cn = np.zeros(nc)  # ... of its constants
    carry = None  # from a composite node: cotangents of this node's end state and constants
    stop, Sp, dCp, Dp, _, moved = sweep.prefix or sweep.start
    kink_b = 0.0  # cotangent of the time of the switch that starts the node after this one
    for si in range(len(nodes) - 1, stop, -1):
        node = nodes[si]
        try:
            Sn, Cn, carry, kink_b = _node(pb, node, k, si, Sn, Cn, carry, kink_b, nodes, flow_idx)
        except RuntimeError as exc:
            raise IntegrationFailure(exc, node.seg) from None
    # (Sn, Cn): cotangents of the tangents at the start of piece stop + 1
    return Dp[k] + Cn @ dCp + Sn @ Sp + (kink_b * moved if moved is not None else 0.0)


def _node(pb, node, k, si, Sn, Cn, carry, kink_b, nodes, flow_idx):
    """The cotangents at the start of ``node``'s piece from those at the start of the next:
    ``(Sn, Cn, carry, kink_b)`` for the piece before it."""
    s, mp = node.seg, node.maps
    nx, nq = mp.nx, mp.nq
    dte_b = (1.0 if k in pb.event_functionals(si) else 0.0) + kink_b
    kink_b = 0.0
    A_b, Cb, dte_b = _transition(pb, node, Sn, Cn, dte_b)
    if carry is not None:
        A_b = A_b + carry[0]
        Cb[flow_idx] += carry[1]
    fi = pb.f[k]
    if node.kind in ("event", "breakpoint") and k in pb.kinks:
        # an extremum read at the end of this piece, on its switch, moves with it
        dte_b += sum(sign * pb.rate(fi, mp, node.c, s.ts, xo, t)
                     for kk, sign, t, X0o, _, _, xo in node.probes if kk == k and X0o is node.X0)
    if node.kind == "event":
        gx, gc, gdot = node.ginfo
        A_b -= gx * (dte_b / gdot)
        Cb -= gc * (dte_b / gdot)
    elif node.kind == "breakpoint":
        Cb += node.ginfo * dte_b
    Sb = np.zeros(nx + nq)
    pairs = []
    for (kk, sign, t, X0o, Po, outo, xo) in node.probes:
        if kk != k:
            continue
        w, wc = pb.output_row(fi, mp, node.c, s.ts, xo, t)
        Cb += sign * wc
        if X0o is None:
            Sb += sign * w  # read at the piece's start
            if k in pb.kinks:  # on a switch, whose time moves too
                kink_b += sign * pb.rate(fi, mp, node.c, s.ts, xo, t)
        elif X0o is node.X0:
            A_b = A_b + sign * w  # read at the piece's end
        else:
            pairs.append((X0o, Po, outo, sign * w))
    if node.comp is not None:
        J, dC1 = node.comp
        g = np.concatenate([A_b, [0.0]]) @ J + Cb @ dC1
        nxq = nodes[si - 1].maps.nx + nq
        return None, np.zeros(pb.nc), (g[:nxq], g[nxq:]), kink_b
    pairs.insert(0, (node.X0, node.P, node.out, A_b))
    for X0_, P_, out_, seed in pairs:
        if not np.any(seed):
            continue
        xb0, pb_ = mp.reverse(X0_, P_, out_, np.concatenate([seed, [0.0]]), flow_idx)
        Sb += xb0[:-1]
        Cb += pb_[:pb.nc]
    return Sb, Cb, None, kink_b


def _transition(pb, node, Sn, Cn, dte_b):
    """The transpose of the jump after ``node``'s piece: cotangents ``(A_b, Cb, dte_b)`` of its
    end state, the constants and its end time from those of the next piece's start."""
    nx, nq = node.maps.nx, node.maps.nq
    nc, np_ = pb.nc, pb.np
    Cb = np.zeros(nc)
    A_b = np.zeros(nx + nq)
    if node.trans is None or Sn is None:
        return A_b, Cb, dte_b
    s = node.seg
    Vx, Vc, Vt, f_minus, f_plus, Vv, sel = node.trans
    dte_b -= float(f_plus @ Sn)
    nn = len(sel)
    dV_b = np.zeros(Vx.shape[0])
    dV_b[sel] += Sn[:nn]
    dxe_b = np.zeros(nx + nq)
    dxe_b[nx:] += Sn[nn:]
    keep = np.ones(nc, dtype=bool)
    if s.captured:
        Hv, Hp = (np.array(v) for v in pb.hold_jac(Vv, pb.tape.pv))
        for kk in s.captured:
            sl = pb.sim.modes.hold_slices[kk]
            r = slice(sl.start - np_, sl.stop - np_)
            dV_b += Hv[r].T @ Cn[sl]
            Cb[:np_] += Hp[r].T @ Cn[sl]
            keep[sl] = False
    Cb[keep] += Cn[keep]
    dxe_b[:nx] += Vx.T @ dV_b
    Cb += Vc.T @ dV_b
    dte_b += float(Vt @ dV_b)
    A_b += dxe_b
    dte_b += float(f_minus @ dxe_b)
    return A_b, Cb, dte_b

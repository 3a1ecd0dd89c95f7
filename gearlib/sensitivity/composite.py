"""Composite pieces of the adjoint: the Jacobian of a transition and the piece after it,
computed forward, where a backward solve is ill-conditioned.

A Stribeck breakaway starts at zero slip with zero slip acceleration (a grazing start) on the
unstable slope of the friction law. The adjoint's backward solve of the piece after it carries
a cotangent dominated by the slip-speed direction, which the growth amplifies without bound and
the jump then multiplies by (nearly) zero. Forward from the seeds of :func:`seeds`, the piece's
Jacobian takes only the directions the jump produces, as forward tangents do, and the reverse
sweep applies its transpose to the cotangent (and skips the transition's). The last piece of a
slip phase before its lock-up is composite too: there the slip runs into zero on the same
slope, and the backward solve would start from the event time's cotangent along the slip.
"""
from __future__ import annotations

import numpy as np

from . import chain
from .checks import consensus
from .locate import to_event
from .problem import sizes

#: step limit of a composite piece's forward Jacobian; its pieces take at least 1000 steps
#: (max_step_size 1/1000)
COMPOSITE_STEPS = 20000


def seeds(pb, prev, nq, idx):
    """Seeds ``(dX0, dP, dC1, scales)`` of a composite piece, the piece after the transition
    ending node ``prev``: the images under the jump (the identity where ``prev`` is an earlier
    piece of the same segment) of the unit tangents of prev's end state and of the adjoint's
    constants ``idx`` (one column each).

    ``scales``: the column magnitudes for :meth:`ModeMaps.tangent_flow`. A constant's column is
    scaled by its size, as parameter tangents are. A state's unit tangent moves the event by
    ``dte`` (hundreds of seconds per radian at a breakaway behind a stiff shaft); its column
    carries ``f dte`` terms that cancel in the continuous states but leave the overshoot of the
    located event in the new slip, times ``dte``: scaled by ``1 / max(|dte|, 1 s)``, the error
    test is not driven by that column."""
    nc = pb.nc
    nxq = prev.maps.nx + nq
    ncol = nxq + len(idx)
    A0 = np.zeros((nxq, ncol))
    A0[:, :nxq] = np.eye(nxq)
    dC0 = np.zeros((nc, ncol))
    dC0[idx, nxq + np.arange(len(idx))] = 1.0
    dt = chain.dte(prev, A0, dC0)
    S1, dC1 = chain.jump(pb, prev, A0, dC0, dt)
    sc = np.concatenate([1.0 / np.maximum(np.abs(dt[:nxq]), 1.0),
                         sizes(np.asarray(prev.c, float)[idx])])
    return (np.vstack([S1, np.zeros((1, ncol))]), np.vstack([dC1, np.zeros((3, ncol))]), dC1, sc)


def flow(pb, mp, s, X0, P, comp, located, flow_idx, counts, check=False):
    """End state, Jacobian columns and P of a composite piece (``comp``: its :func:`seeds`),
    or None where the adjoint cannot transpose it (then the adjoint takes forward tangents
    through its transient).

    All columns are integrated in one solve, with at most ``COMPOSITE_STEPS`` steps. Where
    that fails and the piece does not end at an event (whose location must be one for all
    columns), one solve per column. Where that fails too: None. With ``check`` (the first piece
    after a breakaway, where forward mode checks its steps too), None also where the columns
    move in :func:`_check`. ``counts``: the composite statistics and the step checks' counts,
    incremented."""
    from ..simulate import quiet_stderr
    dX0, dP, _, sc = comp
    ends_at_event = located and s.end[0] == "event"
    kind = None
    with quiet_stderr():  # IDAS's own message of a failed try
        try:
            xe, A = mp.tangent_flow(True, X0, P, dX0, dP, sc, COMPOSITE_STEPS)
            if ends_at_event:
                xe, A, P = to_event(pb, mp, s, X0, P, xe, A, (dX0, dP), sc, flow_idx,
                                    COMPOSITE_STEPS)
            kind = "joint"
        except RuntimeError:
            pass
        if kind is None and not ends_at_event:
            try:
                cols = [mp.tangent_flow(True, X0, P, dX0[:, [j]], dP[:, [j]], sc[[j]],
                                        COMPOSITE_STEPS) for j in range(dX0.shape[1])]
                xe, A, kind = cols[0][0], np.hstack([a for _, a in cols]), "columns"
            except RuntimeError:
                pass
        if kind is None or (check and not _check(mp, X0, P, dX0, dP, sc, A, counts[1])):
            return None
    counts[0][kind] += 1
    return xe, A, P


def _check(mp, X0, P, dX0, dP, sc, A, step_counts):
    """False where a composite piece's columns ``A`` are not confirmed by integrations with
    other steps (:func:`consensus`), or where it cannot be integrated again. One column is
    integrated again: a fixed random combination of the seeds, each at its integrated scale
    ``sc`` (all of them would double the adjoint's cost through stick-slip chatter)."""
    rng = np.random.default_rng(0)
    r = rng.uniform(0.5, 1.5, len(sc)) * rng.choice([-1.0, 1.0], len(sc)) * sc
    verdict, _ = consensus(mp, X0, P, dX0 @ r[:, None], dP @ r[:, None], [1.0],
                           A @ r[:, None], COMPOSITE_STEPS)
    step_counts["moved" if verdict in ("replaced", "twinned") else verdict] += 1
    return verdict == "agreed"

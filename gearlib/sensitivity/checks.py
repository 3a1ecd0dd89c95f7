"""Checks of the tangents through fast unstable transients, by integrations with other steps.

IDAS occasionally accepts an inaccurate integration of a Stribeck escape (a slip growing at
1e5-1e7 /s after a breakaway), and which step sequence meets one depends on the last bits of
the arithmetic. The first piece after an event into such a transient is therefore integrated
again at other tolerances (:func:`consensus`): where another integration agrees with the
sweep's, it stands; where two others agree with each other and not with it, theirs replaces
it; where no two agree, forward mode carries both tangent sets on to the outputs and warns
where the derivatives differ there (:func:`twin_check`): the end of the piece is no measure of
the error in the outputs.
"""
from __future__ import annotations

import warnings

import numpy as np

#: two integrations of a piece agree when every tangent column is within this fraction of its
#: size
STEP_CHECK_TOL = 1e-2
#: derivatives of the two tangent sets that differ by more than this (relative) are a warning
TWIN_TOL = 1e-2
#: the tolerance factors of the re-integrations, tried in this order as far as needed
FACTORS = (0.1, 10.0, 0.3)


def consensus(mp, X0, P, dX0, dP, pbar, A, max_steps=None):
    """The tangents ``A`` of a fine piece against integrations of the same piece with other
    steps (at the ``FACTORS`` times the tolerances, as far as needed): ``(verdict, alt)``.
    "agreed": one of them agrees with ``A`` (every column within ``STEP_CHECK_TOL`` of its
    size); "replaced": two of them agree with each other and not with ``A``, ``alt`` the first
    of the two as ``(end state, tangents)``; "twinned": no two agree, ``alt`` the first other
    integration; "unchecked": none could be integrated (IDAS ran out of steps), ``alt`` None."""
    from ..simulate import quiet_stderr

    def close(a, b):
        scale = np.maximum(np.linalg.norm(b, axis=0), np.finfo(float).tiny)
        return np.max(np.linalg.norm(a - b, axis=0) / scale) <= STEP_CHECK_TOL

    alts = []
    for factor in FACTORS:
        try:
            with quiet_stderr():
                alt = mp.tangent_flow(True, X0, P, dX0, dP, pbar, max_steps, tol_factor=factor)
        except RuntimeError:
            continue
        if close(A, alt[1]):
            return "agreed", alt
        if any(close(a[1], alt[1]) for a in alts):
            return "replaced", next(a for a in alts if close(a[1], alt[1]))
        alts.append(alt)
    return ("twinned", alts[0]) if alts else ("unchecked", None)


def step_check(mp, X0, P, seeds, pbar, xe, A, counts):
    """The first piece after an event into a fast unstable transient, checked by
    :func:`consensus`: ``(xe, A, A2)``, the piece's end state and tangents (the sweep's own, or
    those of two other integrations that agree with each other where the sweep's does not)
    and, where no two of them agree, a second tangent set ``A2`` to carry on (else None).
    ``counts[verdict]`` is incremented."""
    verdict, alt = consensus(mp, X0, P, *seeds, pbar, A)
    counts[verdict] += 1
    if verdict == "replaced":
        return alt[0], alt[1], None
    return xe, A, (alt[1] if verdict == "twinned" else None)


def twin_check(D, twin, functionals, wrt, stacklevel):
    """The derivatives of the first tangent set (``twin = (columns, time, mode)`` of the
    second's start, see :func:`step_check`), with a warning where the second differs by more
    than ``TWIN_TOL`` (relative, with a floor of 1e-6 of the output's largest derivative).
    Either can be the better one, so the warning gives both (``stacklevel``: of the user's
    call)."""
    n, t0, mode = twin
    D1, D2 = D[:, :n], D[:, n:]
    floor = 1e-6 * np.max(np.abs(D1), axis=1, keepdims=True)
    rel = np.abs(D1 - D2) / np.maximum(np.maximum(np.abs(D1), np.abs(D2)), floor + 1e-300)
    k, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
    if rel[k, j] > TWIN_TOL:
        warnings.warn(
            f"the forward derivatives through the fast unstable transient after the event at "
            f"t = {t0:.9g} s (mode {mode}) depend on the integrator's steps: d "
            f"{functionals[k].name}/d {wrt[j]} is {D1[k, j]:.6g}, and {D2[k, j]:.6g} with "
            f"that piece integrated with other steps ({rel[k, j]:.2g} apart). They are "
            f"ill-conditioned there at this tolerance; compare another rtol",
            UserWarning, stacklevel=stacklevel)
    return D1

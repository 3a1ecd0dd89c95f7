"""The chain rule across one piece's end: what a sweep keeps of a piece (:class:`Node`), the
derivative of the time that ends it and the jump of the tangents through the transition.

Tangents are fixed-time state sensitivities ``s = dx/dp`` and the derivatives ``dC`` of the
constants. An event at ``t_e`` moves by ``dte = -(g_x s + g_c dC) / (dg/dt)`` (the implicit
function theorem on its guard ``g``), a breakpoint by ``dt_b/dc dC``; across it,
``s+ = dPhi (s- + f- dte) + dPhi_c dC + dPhi_t dte - f+ dte``, with ``Phi`` the transition
and ``f-``, ``f+`` the state derivatives of the two modes there, evaluated from the model (so
that a continuous transition cancels exactly, however large ``dte`` is).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Node:
    """What a forward sweep keeps of one piece for the reverse sweep: the piece and its mode's
    maps, the constants ``c`` it was integrated with, its solve (``X0``, ``P``, ``out``) and end
    state ``x_end``; ``kind``: how it ends ("event", "breakpoint", "split", "final");
    ``ginfo``: for an event ``(g_x, g_c, dg/dt)``, for a breakpoint ``dt_b/dc``; ``trans``:
    ``(V_x, V_c, V_t, f-, f+, V, selection)`` of the transition after it; ``probes``: the outputs
    read in it, ``(functional, sign, t, X0, P, out, x_t)``; ``comp``: for a composite piece
    of the adjoint, ``(d [x; q; tau](end) / d columns, d c / d columns)``; ``f_end``: the
    state and quadrature rates at the end; ``g_end``: an event's guard at the located end;
    ``dte``: d (end time) / d tangent columns."""
    seg: object
    maps: object
    c: np.ndarray
    X0: np.ndarray = None
    P: np.ndarray = None
    out: object = None
    x_end: np.ndarray = None
    kind: str = "final"
    ginfo: object = None
    trans: tuple = None
    probes: list = field(default_factory=list)
    comp: tuple = None
    f_end: np.ndarray = None
    g_end: float = None
    dte: np.ndarray = None


def dte(node, A, dC):
    """Derivative of the time that ends ``node``'s piece w.r.t. the tangent columns (``A``: of
    its end state, ``dC``: of the constants)."""
    if node.kind == "event":
        gx, gc, gdot = node.ginfo
        return -(gx @ A + gc @ dC) / gdot
    if node.kind == "breakpoint":
        return node.ginfo @ dC
    return np.zeros(A.shape[1])


def jump(pb, node, A, dC, dt):
    """Tangents ``(S, dC)`` at the start of the next piece from those at the end of ``node``'s
    (``A``, ``dC``), through its transition, the end moving by ``dt`` (see the module
    docstring)."""
    Vx, Vc, Vt, f_minus, f_plus, Vv, sel = node.trans
    nx = node.maps.nx
    dxe = A + np.outer(f_minus, dt)  # total derivative of the state at the event
    dV = Vx @ dxe[:nx] + Vc @ dC + np.outer(Vt, dt)
    dC = pb.capture(node.seg, Vv, dV, dC)
    return np.vstack([dV[sel], dxe[nx:]]) - np.outer(f_plus, dt), dC

"""Which parameters a flattened model uses, and which free parameters a computed one comes from
(for the messages about a bad value and for the sensitivities' warning about an unused one)."""
from __future__ import annotations

import casadi as ca

from .component import Hold
from .symbolic import residual


def unused(flat):
    """The free parameters of ``flat`` that nothing uses: no equation (also of a mode), no
    invariant, no time event, no computed parameter and no start value depends on them."""
    exprs = [eq.res for eq in flat.equations] + [e for e, _ in flat.time_events]
    exprs += [x for first, period, _ in flat.periodic_events for x in (first, period)]
    if flat.bound:
        exprs.append(flat.bound_exprs)
    for el in flat.mode_elements:
        for mode in el.modeset.modes.values():
            for eq in mode.equations:
                if isinstance(eq, Hold):
                    exprs += [x for x in (eq.expr, eq.reaction, eq.capacity) if x is not None]
                else:
                    exprs.append(residual(eq))
            invs = mode.invariants + ([mode.pinned.invariant] if mode.pinned else [])
            exprs += [inv.expr for inv in invs]
    used = {s.element_hash() for e in exprs for s in ca.symvar(ca.SX(e))}
    starts = {v.owner._params[v.spec.start].full_name for v in flat.variables
              if isinstance(v.spec.start, str) and v.spec.start in v.owner._params}
    return [name for name, sym, _, _ in flat.free
            if sym.element_hash() not in used and name not in starts]


def free_names_in(flat, expr):
    """The free parameters ``expr`` depends on."""
    hashes = {s.element_hash() for s in ca.symvar(ca.SX(expr))}
    return [name for name, sym, _, _ in flat.free if sym.element_hash() in hashes]


def sources_of_bound(flat, k):
    """The free parameters the ``k``-th computed parameter depends on, as text."""
    names = free_names_in(flat, flat.bound_exprs[k])
    return ", ".join(names) if names else "constants"


def sources_of_component(flat, comp):
    """The free parameters that ``comp``'s computed parameters are computed from."""
    out = []
    own = {f"{comp.full_name}.{n}" if comp.full_name else n for n in comp._params}
    for k, (name, _, _, _) in enumerate(flat.bound):
        if name in own or any(name.startswith(o + "[") for o in own):
            out += [n for n in free_names_in(flat, flat.bound_exprs[k]) if n not in out]
    return out


def numeric_values(comp, num):
    """``comp``'s parameters as numbers (None: not given) for its ``check_values``, from
    ``num``: {full parameter name: value or None}."""
    vals = {}
    for pname, par in comp._params.items():
        sc = par.scalars()
        if isinstance(par.value, list):
            vals[pname] = [num.get(n) for n, _, _ in sc]
        else:
            vals[pname] = num.get(sc[0][0]) if par.given else None
    return vals

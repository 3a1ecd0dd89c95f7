"""Structural checks on a component tree that are clearer before the equations are reduced.

:func:`check_references`: every network of connectors whose class declares
``needs_reference = True`` (electrical pins) must contain a port of a component whose class
declares ``provides_reference = True`` (a ground). A floating circuit determines its potentials
only up to a constant; the reduction would report that as an anonymous redundant equation, this
check names the circuit instead.

Networks are built from the connection sets, linked through components: by default all
reference-needing ports of one domain of a leaf component are conductively joined; a component
class can say otherwise with ``pin_groups`` (a tuple of tuples of port names, each tuple one
conductive group, e.g. ``(("p",), ("n",))`` for an ideal voltmeter or the two windings of a
transformer). Composite components are joined only through their children.
"""
from __future__ import annotations

from .errors import StructureError

__all__ = ["check_references"]


def _needs_reference(port):
    return bool(getattr(type(port), "needs_reference", False))


def check_references(flat):
    """Raise :class:`StructureError` naming every network without a reference (see module doc).

    ``flat`` is a :class:`gearlib.FlatSystem` (its ``components``) or a root component.
    """
    components = getattr(flat, "components", None)
    if components is None:
        components = list(flat.walk())
    parent = {}
    ports = {}

    def find(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    def union(a, b):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb

    for comp in components:
        for port in comp._ports.values():
            if _needs_reference(port):
                parent[id(port)] = id(port)
                ports[id(port)] = port
    if not ports:
        return
    for comp in components:
        for a, b in comp._connections:
            if id(a) in ports and id(b) in ports:
                union(id(a), id(b))
    referenced = set()
    for comp in components:
        own = [p for p in comp._ports.values() if id(p) in ports]
        if not own:
            continue
        groups = getattr(comp, "pin_groups", None)
        if groups is not None:
            groups = [[comp._ports[n] for n in g if n in comp._ports] for g in groups]
        elif not comp._children:
            by_domain = {}
            for p in own:
                by_domain.setdefault(p.domain, []).append(p)
            groups = list(by_domain.values())
        else:
            groups = []
        for g in groups:
            for p in g[1:]:
                union(id(g[0]), id(p))
        if getattr(comp, "provides_reference", False):
            referenced.update(id(p) for p in own)
    ok_roots = {find(k) for k in referenced}
    floating = {}
    for k, port in ports.items():
        r = find(k)
        if r not in ok_roots:
            floating.setdefault(r, []).append(port)
    if not floating:
        return
    lines = []
    for members in floating.values():
        comps = []
        for p in members:
            if p.owner not in comps and not p.owner._children:
                comps.append(p.owner)
        if not comps:
            comps = [members[0].owner]
        domain = members[0].domain or "connector"
        names = ", ".join(c.describe() for c in comps[:12]) + (", ..." if len(comps) > 12 else "")
        pins = ", ".join(p.full_name for p in members[:8]) + (", ..." if len(members) > 8 else "")
        lines.append(f"{domain} circuit of {names} (pins {pins}) has no reference potential")
    raise StructureError(
        f"{flat.model.describe() if hasattr(flat, 'model') else flat.describe()}: "
        + "; ".join(lines)
        + ". Its potentials are determined only up to a constant: connect a Ground (or another "
          "component providing a reference) to one of its pins.")

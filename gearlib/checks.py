"""Structural checks on a component tree that are clearer before the equations are reduced.

:func:`check_references`: every network of connectors whose class declares
``needs_reference = True`` (electrical pins, heat ports) must contain a port of a component whose
class declares ``provides_reference = True`` (a ground; a HeatCapacitor or a fixed temperature).
A floating circuit determines its potentials only up to a constant; the reduction would report
that as an anonymous redundant equation, this check names the circuit instead. A thermal network
of conductors alone is ill-posed in the same way (its temperatures are free up to a constant, and
heat put into it has nowhere to go); one with a capacitor has its temperature as a state (as in
MSL, it needs no other reference).

Networks are built from the connection sets, linked through components: by default all
reference-needing ports of one domain of a leaf component are conductively joined; a component
class can say otherwise with ``pin_groups`` (a tuple of tuples of port names, each tuple one
conductive group, e.g. ``(("p",), ("n",))`` for an ideal voltmeter or the two windings of a
transformer). Composite components are joined only through their children.

:func:`check_massless_friction`: warns when a friction element (a class with ``slip_flanges``,
the names of its flanges that slide) sits on a mechanical node without inertia that a compliance
drives. Nodes are connection sets of the mechanical domains (rotational and translational ports,
:data:`MECHANICAL_DOMAINS`) joined through ``rigid_groups`` (port names of a component that move
rigidly together, e.g. both flanges of an inertia or of a gear, or the rotational and the
translational flange of a rolling wheel, so that a vehicle mass behind a wheel gives the wheel
shaft its inertia); a node has inertia if it holds a port of a class with ``inertial = True``
(an Inertia, a Mass), is held if it holds one of a class with ``fixes_motion = True``, and is
driven by a compliance through a port of a class with ``compliant = True``.

:func:`advise_structure_error`: a structural error of the reduction, with the advice of the
components that know why their equations can cause it (a component method
``structure_advice(message, root_of)``, see :func:`advise_structure_error`).
"""
from __future__ import annotations

import warnings

from .errors import StructureError

__all__ = ["check_references", "check_massless_friction", "advise_structure_error",
           "MECHANICAL_DOMAINS"]

#: Connector domains whose nodes :func:`check_massless_friction` follows (through the
#: ``rigid_groups`` of components, also across domains: an IdealRollingWheel joins both).
MECHANICAL_DOMAINS = ("rotational", "translational")


def _needs_reference(port):
    return bool(port.needs_reference)


def check_references(flat):
    """Raise :class:`StructureError` naming every network without a reference (see module doc).

    ``flat`` is a :class:`gearlib.FlatSystem` (its ``components``) or a root component.
    """
    components = getattr(flat, "components", None)
    if components is None:
        components = list(flat.walk())
    floating = _floating_networks(components)
    if floating:
        what = flat.model.describe() if hasattr(flat, "model") else flat.describe()
        raise StructureError(f"{what}: " + _floating_message(floating))
    return []


def _floating_networks(components):
    """The networks of reference-needing ports that no ``provides_reference`` component
    reaches: lists of their ports."""
    parent, ports = {}, {}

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
    for comp in components:
        for a, b in comp._connections:
            if id(a) in ports and id(b) in ports:
                union(id(a), id(b))
    referenced = set()
    for comp in components:
        own = [p for p in comp._ports.values() if id(p) in ports]
        if not own:
            continue
        for g in _conductive_groups(comp, own):
            for p in g[1:]:
                union(id(g[0]), id(p))
        if comp.provides_reference:
            referenced.update(id(p) for p in own)
    ok_roots = {find(k) for k in referenced}
    floating = {}
    for k, port in ports.items():
        if find(k) not in ok_roots:
            floating.setdefault(find(k), []).append(port)
    return list(floating.values())


def _conductive_groups(comp, own):
    """The groups of ``comp``'s ports ``own`` that it joins internally (``pin_groups``; by
    default all ports of one domain of a leaf component, none of a composite)."""
    if comp.pin_groups is not None:
        return [[comp._ports[n] for n in g if n in comp._ports] for g in comp.pin_groups]
    if comp._children:
        return []
    by_domain = {}
    for p in own:
        by_domain.setdefault(p.domain, []).append(p)
    return list(by_domain.values())


def _floating_message(floating):
    """What is floating, and what to connect."""
    lines, domains = [], []
    for members in floating:
        comps = []
        for p in members:
            if p.owner not in comps and not p.owner._children:
                comps.append(p.owner)
        if not comps:
            comps = [members[0].owner]
        domain = members[0].domain or "connector"
        names = ", ".join(c.describe() for c in comps[:12]) + (", ..." if len(comps) > 12 else "")
        pins = ", ".join(p.full_name for p in members[:8]) + (", ..." if len(members) > 8 else "")
        if domain == "thermal":
            lines.append(f"thermal network of {names} (heat ports {pins}) has neither a "
                         f"HeatCapacitor nor a fixed temperature")
        else:
            lines.append(f"{domain} circuit of {names} (pins {pins}) has no reference potential")
        if domain not in domains:
            domains.append(domain)
    advice = []
    if any(d != "thermal" for d in domains):
        advice.append("Its potentials are determined only up to a constant: connect a Ground (or "
                      "another component providing a reference) to one of its pins.")
    if "thermal" in domains:
        advice.append("Its temperatures are not determined (a network of conductors fixes only "
                      "temperature differences, and no heat can be stored or taken away): "
                      "connect a HeatCapacitor, a FixedTemperature or a PrescribedTemperature "
                      "(gearlib.components.thermal) to one of its heat ports.")
    return "; ".join(lines) + ". " + " ".join(advice)


def check_massless_friction(flat, warn=True):
    """Warn (``UserWarning``) about friction elements on a massless node driven by a compliance;
    returns the findings as ``[(element full name, message)]`` (the simulator repeats them when
    an integration in a mode where that element slides fails).

    There the slip speed is not a state but the root of an algebraic balance between the friction
    torque and the spring/damper torque: with velocity-weakening (Stribeck) friction that balance
    can lose its solution (the solver fails or stalls), without damping the sliding mode cannot be
    formed. ``flat`` is a :class:`gearlib.FlatSystem` (its ``components``) or a root component.
    """
    components = getattr(flat, "components", None)
    if components is None:
        components = list(flat.walk())
    parent = {}
    notes = []

    def find(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    def union(a, b):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb

    ports = {}
    for comp in components:
        for port in comp._ports.values():
            if port.domain in MECHANICAL_DOMAINS:
                parent[id(port)] = id(port)
                ports[id(port)] = port
    if not ports:
        return notes
    for comp in components:
        for a, b in comp._connections:
            if id(a) in ports and id(b) in ports:
                union(id(a), id(b))
        for group in comp.rigid_groups:
            ids = [id(comp._ports[n]) for n in group if n in comp._ports]
            for k in ids[1:]:
                union(ids[0], k)
    held, driven = set(), {}
    for comp in components:
        own = [find(id(p)) for p in comp._ports.values() if id(p) in ports]
        if comp.inertial or comp.fixes_motion:
            held.update(own)
        if comp.compliant:
            for r in own:
                driven.setdefault(r, []).append(comp)
    for comp in components:
        for name in comp.slip_flanges:
            port = comp._ports.get(name)
            if port is None:
                continue
            r = find(id(port))
            if r in held or r not in driven:
                continue
            members = [p.full_name for k, p in ports.items() if find(k) == r]
            by = ", ".join(c.describe() for c in driven[r][:4])
            text = (f"{comp.describe()}: the node at {port.full_name} ({', '.join(members[:8])}) "
                    f"has no inertia and is driven by {by}: the slip speed is then an algebraic "
                    f"unknown of the balance of friction and shaft torque, which is ill-posed for "
                    f"velocity-weakening (Stribeck) friction and without damping (the solver may "
                    f"fail or stall). Put an inertia on {port.full_name} (a small one will do).")
            notes.append((comp.full_name, text))
            if warn:
                warnings.warn(text, UserWarning, stacklevel=3)
    return notes


def advise_structure_error(flat, modes, exc):
    """``exc`` (a :class:`StructureError` of the reduction of ``flat``, a FlatSystem with its
    :class:`gearlib.modes.ModeManager` ``modes``) with the advice of its components appended, or
    ``exc`` itself where none has any.

    A component class may define ``structure_advice(message, root_of) -> str | None``:
    ``message`` is the error text, ``root_of(sym)`` the full name of the variable that the
    mode-independent alias relations (connections, gears) make ``sym`` an alias of, or None
    where they make it a constant (always None where the error is in those relations
    themselves). It returns a sentence naming the component, or None."""
    try:
        st = modes.base()[0].clone()
    except StructureError:
        st = None  # the mode-independent relations themselves fail: no aliases to report

    def root_of(sym):
        if st is None:
            return None
        i = st.uid.get(sym.element_hash())
        if i is None:
            return None
        r = st.find(i)[0]
        return None if r < 0 else st.name(r)  # a constant, or a combination of several

    message = str(exc)
    advice = []
    for comp in flat.components:
        text = comp.structure_advice(message, root_of)
        if text:
            advice.append(text)
    if not advice:
        return exc
    return StructureError(" ".join([message] + advice))

"""What a sensitivity analysis differentiates: functionals of a run and their spec strings.

A :class:`Functional` is a signal at a time, its integral over a window, its maximum or
minimum over a window, the time of a crossing of a level, or the time of a mode switch of a
clutch; :func:`parse` reads the command line's spellings of them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import GearlibError


# ---- what to differentiate -----------------------------------------------------------------------
@dataclass(frozen=True)
class Functional:
    """An output of a run: ``kind`` is "at", "integral", "max", "min", "crossing" or "event".

    ``signal``: a model variable name or a name in the ``signals`` table passed to
    :func:`sensitivity` (for "event": a mode element, e.g. a clutch); ``t``: time for "at";
    ``a, b``: window; ``level``: the level of a "crossing", or the mode code an "event" switches
    to; ``which``: "first" or "last" crossing or event; ``label``: the key in the result.
    """
    kind: str
    signal: str
    t: float = None
    a: float = None
    b: float = None
    level: object = None
    which: str = "first"
    label: str = None

    @property
    def name(self):
        if self.label:
            return self.label
        if self.kind == "at":
            return f"{self.signal}@{self.t:g}"
        if self.kind == "crossing":
            return f"cross({self.signal}, {self.level})[{self.a:g}:{self.b:g}]"
        if self.kind == "event":
            return f"event({self.signal}->{self.level})[{self.a:g}:{self.b:g}]"
        return f"{self.kind}({self.signal})[{self.a:g}:{self.b:g}]"


def at(signal, t, label=None):
    """``signal`` at time ``t`` (at an event time: the value just after the switch)."""
    return Functional("at", signal, t=float(t), label=label)


def integral(signal, a, b, label=None):
    return Functional("integral", signal, a=float(a), b=float(b), label=label)


def maximum(signal, a, b, label=None):
    return Functional("max", signal, a=float(a), b=float(b), label=label)


def minimum(signal, a, b, label=None):
    return Functional("min", signal, a=float(a), b=float(b), label=label)


def crossing(signal, level, a, b, which="first", label=None):
    return Functional("crossing", signal, a=float(a), b=float(b), level=level, which=which,
                      label=label)


def event_time(component, to_mode, a=-math.inf, b=math.inf, which="first", label=None):
    """Time of the first (last) switch of ``component`` into mode ``to_mode`` in ``[a, b]``."""
    return Functional("event", component, a=float(a), b=float(b), level=int(to_mode),
                      which=which, label=label)


def parse(spec):
    """Parse an output spec of the command line.

    ``name@6.0`` (value at a time), ``int:name@3:8`` (integral), ``max:name@3:8``,
    ``min:name@3:8``, ``cross:name@3:8=120`` (first crossing of 120), ``crosslast:...``,
    ``event:clutch_high@3:8=0`` (time of the first switch of clutch_high into mode 0, stuck).
    """
    s = spec.strip()
    kind = "at"
    if ":" in s.split("@")[0]:
        kind, s = s.split(":", 1)
    if "@" not in s:
        raise GearlibError(f"output {spec!r}: expected NAME@TIME or KIND:NAME@A:B (e.g. "
                           f"output_speed_rpm@6.0, int:clutch_power@3:6)")
    name, rest = s.split("@", 1)
    try:
        if kind == "at":
            return at(name, float(rest), label=spec)
        if kind in ("int", "integral"):
            a, b = (float(v) for v in rest.split(":"))
            return integral(name, a, b, label=spec)
        if kind in ("max", "min"):
            a, b = (float(v) for v in rest.split(":"))
            return (maximum if kind == "max" else minimum)(name, a, b, label=spec)
        if kind in ("cross", "crosslast"):
            win, lev = rest.split("=")
            a, b = (float(v) for v in win.split(":"))
            return crossing(name, float(lev), a, b, "last" if kind == "crosslast" else "first",
                            label=spec)
        if kind in ("event", "eventlast"):
            win, lev = rest.split("=")
            a, b = (float(v) for v in win.split(":"))
            return event_time(name, int(lev), a, b, "last" if kind == "eventlast" else "first",
                              label=spec)
    except ValueError:
        pass
    raise GearlibError(f"output {spec!r}: cannot parse (see gearlib sensitivity --help)")

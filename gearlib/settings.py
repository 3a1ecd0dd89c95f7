"""``NAME=VALUE[unit]`` parameter settings of the command line, converted to SI."""
from __future__ import annotations

import math
import re

from .errors import ParameterError

_SET = re.compile(r"^\s*([A-Za-z_][\w.\[\]]*)\s*=\s*([^\[\]]+?)\s*(?:\[([^\]]*)\])?\s*$")


def parse_sets(items, flat=None):
    """{name: SI value} from ``NAME=VALUE[unit]`` strings; units are converted to the unit the
    parameter declares."""
    from . import units
    out = {}
    for item in items or []:
        m = _SET.match(item)
        if not m:
            raise ParameterError(f"--set {item!r}: expected NAME=VALUE or NAME=VALUE[unit], "
                                 f"e.g. --set k_mc1=3.2e4")
        name, text, unit = m.group(1), m.group(2), m.group(3)
        try:
            value = float(text)
        except ValueError:
            raise ParameterError(f"--set {item!r}: {text!r} is not a number") from None
        if not math.isfinite(value):
            raise ParameterError(f"--set {item!r}: the value must be finite")
        if unit is not None:
            declared = _declared_unit(flat, name)
            try:
                value = units.convert(value, unit, declared)
            except ValueError as exc:
                raise ParameterError(f"--set {item!r}: {exc}") from None
        out[name] = value
    return out


def _declared_unit(flat, name):
    if flat is not None:
        for pname, _, _, par in flat.free:
            if pname == name:
                return par.spec.unit
    raise ParameterError(f"--set {name}: unknown parameter (gearlib params SYSTEM lists them)")

"""Units: parsing, dimension checks and conversion to SI.

gearlib computes in SI. Values in other units are converted explicitly at the boundary, either
with :func:`convert` or by passing a :class:`Quantity` (``Q(96.06, "ozf.in.s2")``) where a
parameter is expected; the parameter then checks that the dimensions agree with its declared unit.

Unit strings multiply with ``.``, ``*``, ``-`` or a space, divide with ``/`` and raise to a power
with ``^n``, ``**n`` or a trailing integer (``m2``, ``s^-1``). ``rad`` is dimensionless but
accepted wherever an angle is meant. ``lb`` and ``oz`` are read as pound-force and ounce-force, as
in the US torque and inertia units lb-in and oz-in-s^2; the masses are ``lbm`` and ``ozm``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .errors import ParameterError

# Base dimensions: kg, m, s, A, K
_DIM = ("kg", "m", "s", "A", "K")


def _d(kg=0, m=0, s=0, A=0, K=0):
    return (kg, m, s, A, K)


_ONE = _d()
_LBF = 4.4482216152605  # N (exact by definition of the pound-force)
_INCH = 0.0254  # m (exact)

# name -> (factor to SI, dimension)
_UNITS = {
    "1": (1.0, _ONE), "": (1.0, _ONE), "rad": (1.0, _ONE), "%": (0.01, _ONE),
    "deg": (math.pi / 180.0, _ONE), "rev": (2.0 * math.pi, _ONE),
    "kg": (1.0, _d(kg=1)), "g": (1e-3, _d(kg=1)),
    "lbm": (0.45359237, _d(kg=1)), "ozm": (0.028349523125, _d(kg=1)),
    "m": (1.0, _d(m=1)), "mm": (1e-3, _d(m=1)), "cm": (1e-2, _d(m=1)),
    "in": (_INCH, _d(m=1)), "ft": (0.3048, _d(m=1)), "km": (1e3, _d(m=1)),
    "mi": (1609.344, _d(m=1)), "mph": (1609.344 / 3600.0, _d(m=1, s=-1)),
    "km/h": (1.0 / 3.6, _d(m=1, s=-1)),
    "s": (1.0, _d(s=1)), "sec": (1.0, _d(s=1)), "ms": (1e-3, _d(s=1)),
    "min": (60.0, _d(s=1)), "h": (3600.0, _d(s=1)),
    "Hz": (1.0, _d(s=-1)), "rpm": (2.0 * math.pi / 60.0, _d(s=-1)),
    "A": (1.0, _d(A=1)), "mA": (1e-3, _d(A=1)), "K": (1.0, _d(K=1)),
    "N": (1.0, _d(kg=1, m=1, s=-2)),
    "lbf": (_LBF, _d(kg=1, m=1, s=-2)), "lb": (_LBF, _d(kg=1, m=1, s=-2)),
    "ozf": (_LBF / 16.0, _d(kg=1, m=1, s=-2)), "oz": (_LBF / 16.0, _d(kg=1, m=1, s=-2)),
    "J": (1.0, _d(kg=1, m=2, s=-2)), "W": (1.0, _d(kg=1, m=2, s=-3)),
    "hp": (745.69987158227022, _d(kg=1, m=2, s=-3)),
    "V": (1.0, _d(kg=1, m=2, s=-3, A=-1)), "Ohm": (1.0, _d(kg=1, m=2, s=-3, A=-2)),
    "ohm": (1.0, _d(kg=1, m=2, s=-3, A=-2)),
    "H": (1.0, _d(kg=1, m=2, s=-2, A=-2)), "mH": (1e-3, _d(kg=1, m=2, s=-2, A=-2)),
    "Wb": (1.0, _d(kg=1, m=2, s=-2, A=-1)), "T": (1.0, _d(kg=1, s=-2, A=-1)),
    "Pa": (1.0, _d(kg=1, m=-1, s=-2)), "GPa": (1e9, _d(kg=1, m=-1, s=-2)),
    "psi": (_LBF / _INCH**2, _d(kg=1, m=-1, s=-2)),
}

_TOKEN = re.compile(r"^([A-Za-z%]+)(?:\^|\*\*)?(-?\d+)?$")


def parse(unit: str):
    """Return ``(factor_to_SI, dimension)`` for a unit string; raise ValueError if unknown."""
    text = unit.strip().replace("²", "2").replace("³", "3").replace("·", ".")
    if text in _UNITS:
        return _UNITS[text]
    factor, dim = 1.0, [0] * len(_DIM)
    # split numerator/denominator groups: a/b/c means a/(b*c)
    groups = text.split("/")
    for gi, group in enumerate(groups):
        sign = 1 if gi == 0 else -1
        for tok in re.split(r"[.* \-]+(?![0-9])", group):
            tok = tok.strip()
            if not tok or tok == "1":
                continue
            m = _TOKEN.match(tok)
            if not m or m.group(1) not in _UNITS:
                raise ValueError(f"unknown unit {tok!r} in {unit!r}")
            f, d = _UNITS[m.group(1)]
            n = int(m.group(2)) if m.group(2) else 1
            factor *= f ** (sign * n)
            for i in range(len(_DIM)):
                dim[i] += sign * n * d[i]
    return factor, tuple(dim)


def dimension_text(dim) -> str:
    parts = [f"{b}^{e}" if e != 1 else b for b, e in zip(_DIM, dim, strict=True) if e]
    return ".".join(parts) or "1"


def convert(value: float, from_unit: str, to_unit: str) -> float:
    """Convert ``value`` from ``from_unit`` to ``to_unit`` (both unit strings)."""
    f1, d1 = parse(from_unit)
    f2, d2 = parse(to_unit)
    if d1 != d2:
        raise ValueError(
            f"cannot convert {from_unit!r} ({dimension_text(d1)}) to {to_unit!r} ({dimension_text(d2)})"
        )
    return value * f1 / f2


def to_si(value: float, unit: str) -> float:
    """Convert ``value`` in ``unit`` to the coherent SI unit of the same dimension."""
    return value * parse(unit)[0]


@dataclass(frozen=True)
class Quantity:
    """A value with a unit, accepted wherever a parameter value is expected."""

    value: float
    unit: str

    def to(self, unit: str) -> float:
        return convert(self.value, self.unit, unit)


Q = Quantity


def check_unit(owner: str, unit: str):
    """Validate a declared unit string (raises ParameterError naming ``owner``)."""
    try:
        parse(unit)
    except ValueError as exc:
        raise ParameterError(f"{owner}: {exc}") from None

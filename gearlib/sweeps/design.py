"""What a sweep runs: its inputs (grid axes and sampled distributions) and the table of design
points made from them.

Grid axes ``NAME=START:STOP:N[unit]`` are evenly spaced and combined full factorial. Sampled
inputs ``NAME=DIST(ARGS)[unit]`` are drawn together by one design of ``n`` points in the unit
cube, mapped through each distribution's quantile function:

- ``mc``: independent uniform numbers (NumPy's PCG64 with the sweep's seed);
- ``lhs``: a Latin hypercube (SciPy's ``qmc.LatinHypercube``): every input's range falls into
  ``n`` strata of equal probability, each holding one point;
- ``sobol``: Saltelli's design for Sobol indices (SALib's ``sample.sobol``, first and total
  order): ``n (d + 2)`` points for ``d`` inputs, ``n`` a power of 2.

Distributions (values in the unit in brackets, converted to the parameter's declared unit):
``uniform(low, high)``, ``normal(mean, std)``, ``truncnormal(mean, std, low, high)`` (a normal
restricted to ``[low, high]``) and ``lognormal(median, sigma)`` (``ln x`` normal with median
``ln median`` and standard deviation ``sigma``, dimensionless). A grid and samples together
give every sampled point at every grid point.
"""
from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import GearlibError

DESIGNS = ("mc", "lhs", "sobol")
#: distribution name -> (its arguments, the indices of those that carry the unit)
DISTRIBUTIONS = {"uniform": (("low", "high"), (0, 1)),
                 "normal": (("mean", "std"), (0, 1)),
                 "truncnormal": (("mean", "std", "low", "high"), (0, 1, 2, 3)),
                 "lognormal": (("median", "sigma"), (0,))}

_NAME = r"\s*([A-Za-z_][\w.\[\]]*?)\s*"
_GRID = re.compile(rf"^{_NAME}=\s*([^:\[\]]+):([^:\[\]]+):([^:\[\]]+?)\s*(?:\[([^\]]*)\])?\s*$")
_SAMPLE = re.compile(rf"^{_NAME}=\s*([a-z]+)\s*\(([^()]*)\)\s*(?:\[([^\]]*)\])?\s*$")


@dataclass(frozen=True)
class Axis:
    """A grid input: ``n`` evenly spaced values from ``start`` to ``stop`` (declared unit)."""
    name: str
    start: float
    stop: float
    n: int

    def values(self):
        return np.linspace(self.start, self.stop, self.n)


@dataclass(frozen=True)
class Distribution:
    """A sampled input: ``kind`` of :data:`DISTRIBUTIONS` with ``args`` (declared unit)."""
    name: str
    kind: str
    args: tuple

    def quantile(self, u):
        """The values at probabilities ``u`` (an array in (0, 1))."""
        from scipy import stats
        a = self.args
        if self.kind == "uniform":
            return a[0] + u * (a[1] - a[0])
        if self.kind == "normal":
            return stats.norm.ppf(u, loc=a[0], scale=a[1])
        if self.kind == "truncnormal":
            lo, hi = (a[2] - a[0]) / a[1], (a[3] - a[0]) / a[1]
            return stats.truncnorm.ppf(u, lo, hi, loc=a[0], scale=a[1])
        return a[0] * np.exp(a[1] * stats.norm.ppf(u))

    def std(self):
        """The standard deviation (for the derivative-based bounds of Sobol indices)."""
        from scipy import stats
        a = self.args
        if self.kind == "uniform":
            return (a[1] - a[0]) / math.sqrt(12.0)
        if self.kind == "normal":
            return a[1]
        if self.kind == "truncnormal":
            return float(stats.truncnorm.std((a[2] - a[0]) / a[1], (a[3] - a[0]) / a[1],
                                             loc=a[0], scale=a[1]))
        return float(stats.lognorm.std(a[1], scale=a[0]))


def parse_grid(text, unit_of):
    """An :class:`Axis` from ``NAME=START:STOP:N[unit]``; ``unit_of(name)`` is the parameter's
    declared unit (it raises for a name that is no settable parameter)."""
    m = _GRID.match(text)
    if not m:
        raise GearlibError(f"--grid {text!r}: expected NAME=START:STOP:N or "
                           f"NAME=START:STOP:N[unit], e.g. --grid T_Lset=100:400:4[lb.in]")
    name, start, stop, n, unit = m.groups()
    try:
        start, stop = _numbers(f"--grid {text!r}", (start, stop))
        count = int(n)
    except ValueError:
        raise GearlibError(f"--grid {text!r}: N = {n!r} must be a whole number of points") \
            from None
    if count < 1 or (count == 1 and start != stop):
        raise GearlibError(f"--grid {text!r}: give N >= 2 points (or START = STOP with N = 1)")
    start, stop = _in_unit(f"--grid {text!r}", (start, stop), unit, unit_of(name))
    return Axis(name, start, stop, count)


def parse_sample(text, unit_of):
    """A :class:`Distribution` from ``NAME=DIST(ARGS)[unit]`` (module docstring)."""
    m = _SAMPLE.match(text)
    if not m:
        raise GearlibError(f"--sample {text!r}: expected NAME=DIST(ARGS) or NAME=DIST(ARGS)[unit], "
                           f"e.g. --sample mu_k=normal(0.3,0.01); distributions: "
                           + ", ".join(f"{k}({', '.join(v[0])})" for k, v in DISTRIBUTIONS.items()))
    name, kind, args, unit = m.groups()
    if kind not in DISTRIBUTIONS:
        from ..errors import did_you_mean
        raise GearlibError(f"--sample {text!r}: no distribution {kind!r}"
                           + did_you_mean(kind, DISTRIBUTIONS) + "; distributions: "
                           + ", ".join(DISTRIBUTIONS))
    names, with_unit = DISTRIBUTIONS[kind]
    values = [v for v in args.split(",") if v.strip()]
    if len(values) != len(names):
        raise GearlibError(f"--sample {text!r}: {kind} takes {len(names)} arguments "
                           f"({', '.join(names)}), got {len(values)}")
    values = list(_numbers(f"--sample {text!r}", values))
    declared = unit_of(name)
    for i in with_unit:
        values[i] = _in_unit(f"--sample {text!r}", (values[i],), unit, declared)[0]
    _check_distribution(text, kind, values)
    return Distribution(name, kind, tuple(values))


def _check_distribution(text, kind, a):
    why = None
    if kind == "uniform" and not a[0] < a[1]:
        why = "low must be below high"
    elif kind in ("normal", "truncnormal") and not a[1] > 0:
        why = "std must be > 0"
    elif kind == "truncnormal" and not a[2] < a[3]:
        why = "low must be below high"
    elif kind == "truncnormal" and (a[2] > a[0] + 5 * a[1] or a[3] < a[0] - 5 * a[1]):
        why = "the bounds leave almost no probability (more than 5 std from the mean)"
    elif kind == "lognormal" and not (a[0] > 0 and a[1] > 0):
        why = "median and sigma must be > 0"
    if why:
        raise GearlibError(f"--sample {text!r}: {why}")


def _numbers(what, items):
    out = []
    for v in items:
        try:
            x = float(v)
        except ValueError:
            raise GearlibError(f"{what}: {v.strip()!r} is not a number") from None
        if not math.isfinite(x):
            raise GearlibError(f"{what}: {v.strip()!r} is not a finite number")
        out.append(x)
    return tuple(out)


def _in_unit(what, values, unit, declared):
    if unit is None:
        return tuple(values)
    from .. import units
    try:
        return tuple(units.convert(v, unit, declared) for v in values)
    except ValueError as exc:
        raise GearlibError(f"{what}: {exc}") from None


# ---- design points ---------------------------------------------------------------------------
def unit_points(dists, n, design, seed):
    """``(points, d)`` points of the unit cube for the sampled inputs (module docstring)."""
    d = len(dists)
    if design == "mc":
        u = np.random.default_rng(seed).random((n, d))
    elif design == "lhs":
        from scipy.stats import qmc
        u = qmc.LatinHypercube(d, seed=np.random.default_rng(seed)).random(n)
    else:
        from SALib.sample import sobol
        u = sobol.sample(sobol_problem(dists), n, calc_second_order=False, seed=seed)
    # quantiles at exactly 0 or 1 are infinite for unbounded distributions
    return np.clip(u, 1e-12, 1.0 - 1e-12)


def sobol_problem(dists):
    """SALib's problem of the sampled inputs on the unit cube."""
    return {"num_vars": len(dists), "names": [s.name for s in dists],
            "bounds": [[0.0, 1.0]] * len(dists)}


def points(axes, dists, n=None, design="mc", seed=0):
    """The design points: a list of ``{name: value}`` (declared units), in run order."""
    if not axes and not dists:
        raise GearlibError("a sweep needs inputs: give --grid NAME=START:STOP:N and/or "
                           "--sample NAME=DIST(...) with --samples N")
    names = [a.name for a in axes] + [s.name for s in dists]
    twice = sorted({x for x in names if names.count(x) > 1})
    if twice:
        raise GearlibError(f"{', '.join(twice)}: given more than once; give each input once")
    if design not in DESIGNS:
        raise GearlibError(f"--design {design!r}: choose one of {', '.join(DESIGNS)}")
    sampled = [{}]
    if dists:
        _check_samples(n, design, axes)
        u = unit_points(dists, n, design, seed)
        cols = [s.quantile(u[:, j]) for j, s in enumerate(dists)]
        sampled = [{s.name: float(c[i]) for s, c in zip(dists, cols, strict=True)} for i in range(len(u))]
    elif n is not None:
        raise GearlibError("--samples is for --sample inputs; a grid alone sets its own count")
    grid = itertools.product(*[a.values() for a in axes])
    return [{**{a.name: float(v) for a, v in zip(axes, g, strict=True)}, **s}
            for g in grid for s in sampled]


def _check_samples(n, design, axes):
    if n is None or n < 1:
        raise GearlibError("--sample inputs need --samples N (N >= 1)")
    if design == "sobol":
        if axes:
            raise GearlibError("--design sobol samples every input; give the grid's inputs as "
                               "--sample NAME=uniform(START,STOP) instead of --grid")
        if n < 2 or n & (n - 1):
            raise GearlibError(f"--design sobol: --samples {n} must be a power of 2 (e.g. 256); "
                               f"the sweep then makes N (d + 2) runs for d inputs")

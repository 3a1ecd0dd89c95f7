"""Signal blocks (Modelica.Blocks): sources and control blocks.

Sources (``SignalSource``, output ``y``) are explicit functions of time (``signal()``):
``Constant``, ``Step``, ``Ramp``, ``Sine``, ``TimeTable``, ``Pulse``, ``Trapezoid``.
Discontinuities and kinks sit at declared breakpoints (``time_events``), where the simulator
ends a segment, so every segment is smooth. ``Pulse`` and ``Trapezoid`` repeat ``n_period``
times, or without end (``-1``, MSL's default: their edges are periodic time events, declared
for the span of each run).

Control blocks: ``Feedback``, ``Add``, ``Product``, ``Gain``, ``Integrator``, ``FirstOrder``,
``Derivative``, ``Limiter`` and the speed controller ``PID`` (paper Eq. 12b with limits,
anti-windup, derivative on measurement or on error; the reading of the paper's gain units is in
``docs/pid_gains.md``).

Elsewhere: :mod:`~gearlib.components.math_blocks` (Division, Abs, Sign, Max, Min, Switch, with
state events at their kinks and jumps) and :mod:`~gearlib.components.tables` (CombiTable1Ds,
CombiTable2Ds).
"""
from __future__ import annotations

import copy
import math
from itertools import pairwise

import casadi as ca

from gearlib import (Component, Option, Parameter, Periodic, RealInput, RealOutput, Variable, der,
                     piecewise, time)
from gearlib.symbolic import segment_time, substitute
from gearlib.errors import ParameterError

__all__ = [
    "SignalSource", "Constant", "Step", "Ramp", "Sine", "TimeTable", "Pulse", "Trapezoid",
    "Feedback", "Add", "Product", "Gain", "Integrator", "FirstOrder", "Derivative", "Limiter",
    "PID",
]


class SignalSource(Component):
    """A block with one output ``y``.

    A source that is an explicit function of time and parameters says so with ``signal()``
    (returning that expression, pieces chosen with ``segment_time``); ``equations()`` is then
    ``y == signal()``. A PID with derivative on error differentiates such a set point
    symbolically (see :class:`PID`).


    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    y = RealOutput("1", "output signal")

    def signal(self):
        """``y`` as an expression of parameters, ``time`` and ``segment_time``, or None."""
        return None

    def equations(self):
        f = self.signal()
        return [] if f is None else [self.y == f]


class Constant(SignalSource):
    """``y = k``.

    Parameters:
        k: Constant output value. Unit `1`; required.

    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    k = Parameter(description="constant output value")

    def signal(self):
        return ca.SX(self.k)


class Step(SignalSource):
    """``y = offset`` before ``start_time``, ``offset + height`` from it on.

    Parameters:
        height: Height of the step. Unit `1`; default `1.0`.
        offset: Output before the step. Unit `1`; default `0.0`.
        start_time: Time of the step. Unit `s`; default `0.0`.

    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    height = Parameter(1.0, description="height of the step")
    offset = Parameter(0.0, description="output before the step")
    start_time = Parameter(0.0, "s", "time of the step")

    def signal(self):
        return self.offset + piecewise([self.start_time], [0, self.height])

    def time_events(self):
        return [self.start_time]


class Ramp(SignalSource):
    """Linear ramp of ``height`` over ``duration`` from ``start_time``, on top of ``offset``.

    Parameters:
        height: Height of the ramp. Unit `1`; default `1.0`.
        duration: Duration of the ramp. Unit `s`; required; must be positive.
        offset: Output before the ramp. Unit `1`; default `0.0`.
        start_time: Start of the ramp. Unit `s`; default `0.0`.

    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    height = Parameter(1.0, description="height of the ramp")
    duration = Parameter(description="duration of the ramp", unit="s", positive=True)
    offset = Parameter(0.0, description="output before the ramp")
    start_time = Parameter(0.0, "s", "start of the ramp")

    def signal(self):
        t0, t1 = self.start_time, self.start_time + self.duration
        rising = (time - t0) * self.height / self.duration
        return self.offset + piecewise([t0, t1], [0, rising, self.height])

    def time_events(self):
        return [self.start_time, self.start_time + self.duration]


class Sine(SignalSource):
    """``y = offset + amplitude sin(2 pi f (time - start_time) + phase)`` from ``start_time``.

    Parameters:
        amplitude: Amplitude. Unit `1`; default `1.0`.
        f: Frequency. Unit `Hz`; default `1.0`; must be non-negative.
        phase: Phase. Unit `rad`; default `0.0`.
        offset: Offset. Unit `1`; default `0.0`.
        start_time: Start time. Unit `s`; default `0.0`.

    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    amplitude = Parameter(1.0, description="amplitude")
    f = Parameter(1.0, "Hz", "frequency", nonnegative=True)
    phase = Parameter(0.0, "rad", "phase")
    offset = Parameter(0.0, description="offset")
    start_time = Parameter(0.0, "s", "start time")

    def signal(self):
        s = self.amplitude * ca.sin(2 * math.pi * self.f * (time - self.start_time) + self.phase)
        return self.offset + piecewise([self.start_time], [0, s])

    def time_events(self):
        return [self.start_time]


class TimeTable(SignalSource):
    """Piecewise-linear interpolation of ``(times[i], values[i])``; the first/last value is held
    outside the table. Knot times and values are parameters (``name.times[i]``), so shift
    profiles can be optimised.

    Parameters:
        times: Knot times, strictly increasing. Unit `s`; required.
        values: Values at the knots. Unit `1`; required.

    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    times = Parameter(description="knot times, strictly increasing", unit="s")
    values = Parameter(description="values at the knots")

    def __init__(self, name=None, **kw):
        super().__init__(name, **kw)
        n_t, n_v = len(self._params["times"].value), len(self._params["values"].value)
        from gearlib.errors import ParameterError
        if n_t != n_v or n_t < 1:
            raise ParameterError(f"{self.describe()}: times and values need the same length >= 1 "
                                 f"(got {n_t} and {n_v})")
        tv = self._params["times"].value
        if all(isinstance(v, float) for v in tv) and any(b <= a for a, b in pairwise(tv)):
            raise ParameterError(f"{self.describe()}: times must be strictly increasing, got {tv}")

    def check_values(self, values):
        tv = values["times"]
        if all(v is not None for v in tv) and any(b <= a for a, b in pairwise(tv)):
            raise ParameterError(f"{self.describe()}: times must be strictly increasing, got {tv}")

    def signal(self):
        ts = ca.vertsplit(self.times)
        vs = ca.vertsplit(self.values)
        pieces = [vs[0]]
        for k in range(len(ts) - 1):
            pieces.append(vs[k] + (vs[k + 1] - vs[k]) * (time - ts[k]) / (ts[k + 1] - ts[k]))
        pieces.append(vs[-1])
        return piecewise(ts, pieces)

    def time_events(self):
        return ca.vertsplit(self.times)



def _check_n_period(v):
    """``n_period``: the number of periods, or -1 for unlimited (MSL)."""
    if isinstance(v, bool) or not isinstance(v, int) or v < -1:
        return "must be an integer >= 0 (the number of periods) or -1 (unlimited)"
    return None


#: the period in force at a segment's start is found with this margin (of a period) after it,
#: so that a segment that starts on an edge takes the period the edge begins
_PHASE_MARGIN = 1e-9


class _PeriodicSource(SignalSource):
    """Shared part of Pulse and Trapezoid: ``n_period`` periods (-1: unlimited, MSL's
    default) of a shape from ``start_time``, ``offset`` before, between the shapes and after
    the last period. Every edge is a time event: a finite train declares each, an unlimited
    one a :class:`gearlib.Periodic` series per edge of a period."""

    period = Parameter(description="time for one period", unit="s", positive=True)
    n_period = Option(-1, "number of periods (-1: unlimited)", check=_check_n_period)
    offset = Parameter(0.0, description="output before start_time and outside the shapes")
    start_time = Parameter(0.0, "s", "start of the first period")

    def shape(self, t0):
        """``(edges, pieces)`` of one period starting at ``t0``: ``pieces[k]`` holds between
        ``edges[k]`` and ``edges[k + 1]``; 0 after the last edge until the next period."""
        raise NotImplementedError

    def _pieces(self):
        edges, pieces = [], [ca.SX(0)]
        for k in range(self.n_period):
            e, p = self.shape(self.start_time + k * self.period)
            edges += e
            pieces += p + [ca.SX(0)]
        return edges, pieces

    def signal(self):
        if self.n_period == -1:
            return self.offset + self._unlimited()
        edges, pieces = self._pieces()
        return self.offset + (piecewise(edges, pieces) if edges else 0)

    def _unlimited(self):
        """The shape of the period that the segment's start falls in (0 before start_time)."""
        k = ca.floor((segment_time - self.start_time) / self.period + _PHASE_MARGIN)
        edges, pieces = self.shape(self.start_time + ca.fmax(k, 0) * self.period)
        body = piecewise(edges, [ca.SX(0)] + pieces + [ca.SX(0)])
        return ca.if_else(k < 0, 0, body)

    def time_events(self):
        if self.n_period == -1:
            return [Periodic(e, self.period) for e in self.shape(self.start_time)[0]]
        return self._pieces()[0]


class Pulse(_PeriodicSource):
    """Pulse train (MSL ``Sources.Pulse``): ``y = offset + amplitude`` for
    ``T_k <= time < T_k + period width / 100``, ``T_k = start_time + k period``,
    ``k = 0 .. n_period - 1``; ``y = offset`` elsewhere. Rising and falling edges are time
    events. ``width = 100`` gives a constant ``offset + amplitude`` over the ``n_period`` periods.

    Parameters:
        period: Time for one period. Unit `s`; required; must be positive.
        offset: Output before start_time and outside the shapes. Unit `1`; default `0.0`.
        start_time: Start of the first period. Unit `s`; default `0.0`.
        amplitude: Amplitude of the pulse. Unit `1`; default `1.0`.
        width: Width of the pulse in % of the period (0 < width <= 100). Unit `1`; default
            `50.0`.
        n_period: Number of periods (-1: unlimited). Build-time option; default `-1`.

    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    amplitude = Parameter(1.0, description="amplitude of the pulse")
    width = Parameter(50.0, "1", "width of the pulse in % of the period (0 < width <= 100)",
                      check=lambda v: None if 0 < v <= 100 else
                      "must be in (0, 100] (a percentage of the period)")

    def shape(self, t0):
        return [t0, t0 + self.period * self.width / 100], [ca.SX(self.amplitude)]


class Trapezoid(_PeriodicSource):
    """Trapezoid train (MSL ``Sources.Trapezoid``): in each period from ``T_k = start_time +
    k period`` (``k = 0 .. n_period - 1``) ``y - offset`` rises linearly from 0 to ``amplitude``
    over ``rising`` [s], stays for ``width`` [s], falls back to 0 over ``falling`` [s] and is 0
    for the rest of the period; ``rising + width + falling <= period``. Every corner is a time
    event (a zero ``rising`` or ``falling`` is a jump there).

    Parameters:
        period: Time for one period. Unit `s`; required; must be positive.
        offset: Output before start_time and outside the shapes. Unit `1`; default `0.0`.
        start_time: Start of the first period. Unit `s`; default `0.0`.
        amplitude: Amplitude of the trapezoid. Unit `1`; default `1.0`.
        rising: Rising duration. Unit `s`; default `0.0`; must be non-negative.
        width: Duration at the amplitude. Unit `s`; default `0.5`; must be non-negative.
        falling: Falling duration. Unit `s`; default `0.0`; must be non-negative.
        n_period: Number of periods (-1: unlimited). Build-time option; default `-1`.

    Ports:
        - `y` (RealOutput, 1): output signal.
    """

    amplitude = Parameter(1.0, description="amplitude of the trapezoid")
    rising = Parameter(0.0, "s", "rising duration", nonnegative=True)
    width = Parameter(0.5, "s", "duration at the amplitude", nonnegative=True)
    falling = Parameter(0.0, "s", "falling duration", nonnegative=True)

    def __init__(self, name=None, **kw):
        super().__init__(name, **kw)
        self.check_values({k: _number(self, k) for k in ("rising", "width", "falling", "period")})

    def check_values(self, values):
        v = [values.get(k) for k in ("rising", "width", "falling", "period")]
        if None not in v and v[0] + v[1] + v[2] > v[3]:
            raise ParameterError(
                f"{self.describe()}: rising + width + falling = {v[0] + v[1] + v[2]:g} s is longer "
                f"than period = {v[3]:g} s; shorten the phases or lengthen the period")

    def shape(self, t0):
        a, r, w, f = self.amplitude, self.rising, self.width, self.falling
        t1, t2, t3 = t0 + r, t0 + r + w, t0 + r + w + f
        up = a * (time - t0) / r  # only chosen in (t0, t1), so r > 0 there
        down = a * (t3 - time) / f
        return [t0, t1, t2, t3], [up, ca.SX(a), down]


# ---- control blocks ---------------------------------------------------------------------------
def _number(comp, name):
    """The numeric value of a parameter at construction, or None (not given or an expression)."""
    v = comp._params[name].value
    return v if isinstance(v, float) else None


def _freeze_structure(comp, name, value, why):
    """Pin a parameter whose construction value chose the equations (e.g. ``T = 0``: ideal
    derivative) so that a later override to a value of the other kind is an error, not ignored."""
    par = comp._params[name]
    spec = copy.copy(par.spec)
    old = spec.check

    def check(v, _old=old):
        if (v == 0) != (value == 0):
            return (f"{comp.describe()} was built {why}; this choice fixes its equations, so "
                    f"build the block again with the new value instead of overriding it")
        return _old(v) if _old is not None else None

    spec.check = check
    par.spec = spec


def _check_limits(comp, hi, lo, values=None):
    """``lo <= hi`` on the construction values, or on the values of a run (``values``)."""
    if values is None:
        vmax, vmin = _number(comp, hi), _number(comp, lo)
    else:
        vmax, vmin = values.get(hi), values.get(lo)
    if vmax is not None and vmin is not None and vmin > vmax:
        raise ParameterError(f"{comp.describe()}: {lo} = {vmin:g} is greater than "
                             f"{hi} = {vmax:g}; the lower limit must not exceed the upper one")


class Feedback(Component):
    """``y = u1 - u2`` (e.g. setpoint minus measurement).


    Ports:
        - `u1` (RealInput, 1): commanded signal; must be connected.
        - `u2` (RealInput, 1): feedback signal; must be connected.
        - `y` (RealOutput, 1): difference u1 - u2.
    """

    u1 = RealInput("1", "commanded signal")
    u2 = RealInput("1", "feedback signal")
    y = RealOutput("1", "difference u1 - u2")

    def equations(self):
        return [self.y == self.u1 - self.u2]


class Add(Component):
    """``y = k1 u1 + k2 u2``.

    Parameters:
        k1: Gain of u1. Unit `1`; default `1.0`.
        k2: Gain of u2. Unit `1`; default `1.0`.

    Ports:
        - `u1` (RealInput, 1): first input; must be connected.
        - `u2` (RealInput, 1): second input; must be connected.
        - `y` (RealOutput, 1): weighted sum.
    """

    k1 = Parameter(1.0, "1", "gain of u1")
    k2 = Parameter(1.0, "1", "gain of u2")
    u1 = RealInput("1", "first input")
    u2 = RealInput("1", "second input")
    y = RealOutput("1", "weighted sum")

    def equations(self):
        return [self.y == self.k1 * self.u1 + self.k2 * self.u2]


class Product(Component):
    """``y = u1 u2``.


    Ports:
        - `u1` (RealInput, 1): first input; must be connected.
        - `u2` (RealInput, 1): second input; must be connected.
        - `y` (RealOutput, 1): product.
    """

    u1 = RealInput("1", "first input")
    u2 = RealInput("1", "second input")
    y = RealOutput("1", "product")

    def equations(self):
        return [self.y == self.u1 * self.u2]


class Gain(Component):
    """``y = k u``.

    Parameters:
        k: Gain. Unit `1`; required.

    Ports:
        - `u` (RealInput, 1): input; must be connected.
        - `y` (RealOutput, 1): output k u.
    """

    k = Parameter(description="gain", unit="1")
    u = RealInput("1", "input")
    y = RealOutput("1", "output k u")

    def equations(self):
        return [self.y == self.k * self.u]


class Integrator(Component):
    """``der(y) = k u``, ``y(0) = y_start``.

    Parameters:
        k: Integrator gain [unit of y per (unit of u . s)]. Unit `1`; default `1.0`.
        y_start: Initial output. Unit `1`; default `0.0`.

    Ports:
        - `u` (RealInput, 1): input; must be connected.
        - `y` (RealOutput, 1): integral.
    """

    k = Parameter(1.0, "1", "integrator gain [unit of y per (unit of u . s)]")
    y_start = Parameter(0.0, "1", "initial output")
    u = RealInput("1", "input")
    y = RealOutput("1", "integral")
    x = Variable("1", "integrator state", start="y_start", state=2)

    def equations(self):
        return [der(self.x) == self.k * self.u, self.y == self.x]



class FirstOrder(Component):
    """First-order lag (MSL ``Continuous.FirstOrder``): ``T der(y) = k u - y``,
    ``y(0) = y_start`` (transfer function ``k / (T s + 1)``); a step of ``u`` by ``h`` from
    ``y = 0`` gives ``y = k h (1 - exp(-t/T))``.

    Parameters:
        k: Gain [unit of y per unit of u]. Unit `1`; default `1.0`.
        T: Time constant. Unit `s`; required; must be positive.
        y_start: Initial output. Unit `1`; default `0.0`.

    Ports:
        - `u` (RealInput, 1): input; must be connected.
        - `y` (RealOutput, 1): output.
    """

    k = Parameter(1.0, "1", "gain [unit of y per unit of u]")
    T = Parameter(description="time constant", unit="s", positive=True)
    y_start = Parameter(0.0, "1", "initial output")
    u = RealInput("1", "input")
    y = RealOutput("1", "output")
    x = Variable("1", "lag state", start="y_start", state=2)

    def equations(self):
        return [self.T * der(self.x) == self.k * self.u - self.x, self.y == self.x]

class Derivative(Component):
    """Derivative ``y = k du/dt``, approximated with time constant ``T`` [s].

    ``T > 0``: transfer function ``k s / (T s + 1)`` in state form ``T der(x) = u - x``,
    ``y = k (u - x) / T``, ``x(0) = x_start`` (default 0, as MSL; give the initial input for a
    start without a kick).
    ``T = 0``: ideal ``y = k der(u)``; the input must then be a state of the model or an alias of
    one (a speed sensor on an inertia is), otherwise the reduction reports a structural
    (high-index) error. ``T`` chooses the equations when the block is built.

    Parameters:
        k: Gain [unit of y . s per unit of u]. Unit `1`; default `1.0`.
        T: Filter time constant (0: ideal derivative). Unit `s`; default `0.01`; must be
            non-negative.
        x_start: Initial filter state for T > 0 (default 0). Unit `1`; default: not given.

    Ports:
        - `u` (RealInput, 1): input; must be connected.
        - `y` (RealOutput, 1): approximate derivative.
    """

    k = Parameter(1.0, "1", "gain [unit of y . s per unit of u]")
    T = Parameter(0.01, "s", "filter time constant (0: ideal derivative)", nonnegative=True)
    x_start = Parameter(None, "1", "initial filter state for T > 0 (default 0)")
    u = RealInput("1", "input")
    y = RealOutput("1", "approximate derivative")
    x = Variable("1", "filter state (low-passed input)", start="x_start", state=2)

    def build(self):
        t = _number(self, "T")
        self.ideal = t == 0.0
        if t is not None:
            _freeze_structure(self, "T", t, "with T = 0 (ideal derivative)" if self.ideal
                              else f"with T = {t:g} s > 0 (filtered derivative)")

    def equations(self):
        if self.ideal and self._params["x_start"].given:
            raise ParameterError(f"{self.describe()}: x_start is the filter state's start value; "
                                 f"an ideal derivative (T = 0) has no filter state")
        if self.ideal:
            return [self.y == self.k * der(self.u), self.x == self.u]  # no filter: x is u
        return [self.T * der(self.x) == self.u - self.x,
                self.y == self.k * (self.u - self.x) / self.T]


class Limiter(Component):
    """``y = min(max(u, u_min), u_max)``; ``u_min`` defaults to ``-u_max``.

    Parameters:
        u_max: Upper limit. Unit `1`; required.
        u_min: Lower limit (default -u_max). Unit `1`; default: not given.

    Ports:
        - `u` (RealInput, 1): input; must be connected.
        - `y` (RealOutput, 1): limited input.
    """

    u_max = Parameter(description="upper limit", unit="1")
    u_min = Parameter(None, "1", "lower limit (default -u_max)")
    u = RealInput("1", "input")
    y = RealOutput("1", "limited input")

    def lower(self):
        return self.u_min if self._params["u_min"].given else -self.u_max

    def check_values(self, values):
        if values["u_min"] is None and values["u_max"] is not None and values["u_max"] < 0:
            raise ParameterError(f"{self.describe()}: u_max = {values['u_max']:g} < 0 with the "
                                 f"default u_min = -u_max = {-values['u_max']:g}; give u_min")
        _check_limits(self, "u_max", "u_min", values)

    def equations(self):
        _check_limits(self, "u_max", "u_min")
        return [self.y == ca.fmin(ca.fmax(self.u, self.lower()), self.u_max)]


class PID(Component):
    """PID speed controller, paper Eq. 12b ``V = kp e + kd de/dt + kI integral(e) dt`` with
    ``e = u_s - u_m`` (setpoint minus measurement), plus:

    - **Limits** ``u_min <= y <= u_max`` [V] (either may be omitted) with **anti-windup** by
      back-calculation: ``der(I) = kI e + (y - y_unsat) / Tt``. The correction is zero inside the
      limits and continuous, so no events are needed. Default ``Tt = sqrt(Ti Td) =
      sqrt(kd / kI)`` (Astrom & Hagglund), or ``Ti = kp / kI`` without derivative; with the
      project gains ``Tt = 0.1 s``. ``anti_windup=False`` integrates ``kI e`` only.
    - **Derivative on measurement** (default): ``D = -kd du_m/dt``, so a setpoint step gives no
      kick (same as ``kd de/dt`` for a constant setpoint). Filter ``Tf`` [s]:
      ``Tf der(D) + D = -kd du_m/dt`` (``kd s / (Tf s + 1)``), ``D(0) = 0``; ``Tf = 0``
      (default, the paper's form) is the ideal derivative. The measurement must be a state or an
      alias of one (a speed sensor on an inertia); ``kd = 0`` at construction removes the
      derivative term (no such requirement).
    - **Derivative on error** (``derivative_on="error"``): ``D = kd de/dt = D_m + D_s``, the
      measurement part ``D_m`` as above and the set-point part ``D_s`` (``kd du_s/dt``,
      filtered). A set point from a source block that is an explicit function of time
      (``Constant``, ``Step``, ``Ramp``, ``Sine``, ``TimeTable``, ``Pulse``, ``Trapezoid``:
      their ``signal()``) is differentiated symbolically; another set point must be a state or
      an alias of one. At a jump of the set point by ``h`` (a ``Step`` or ``Pulse`` edge):

      * ``Tf > 0``: ``D_s = kd (u_s - s0 - x_s) / Tf`` with ``Tf der(x_s) = u_s - s0 - x_s``,
        ``x_s(0) = 0``, ``s0 = us_start`` (default: the source's value at ``t = 0``, so
        ``D(0) = 0`` for a run from ``t = 0``). This is exactly ``kd s / (Tf s + 1)`` applied to
        the set point: a jump gives the kick ``D_s = (kd h / Tf) exp(-(t - t_j) / Tf)``, a ramp
        of slope ``a`` gives ``D_s = kd a (1 - exp(-(t - t_0) / Tf))``.
      * ``Tf = 0``: ``D_s = kd du_s/dt`` piece by piece; the impulse ``kd h delta(t - t_j)`` of
        a jump is not a function and is omitted (``y`` jumps by ``kp h`` only). Its limit for
        ``Tf -> 0`` carries the finite area ``kd h``: where that matters (a motor inductance
        integrates it), use ``Tf > 0``.
    - **Integrator start** ``I_start`` [V]: the initial integral term; a steady start at speed
      ``w`` and load torque ``T`` has ``I_start = k_emf w + R T / k_t``.

    Units: speed signals [rad/s], output [V], ``kp`` [V.s/rad], ``kI`` [V/rad], ``kd``
    [V.s2/rad]. The paper's Table II gains are read per rpm of speed error
    (``kp = Q(0.01, "V/rpm")`` etc., see ``docs/pid_gains.md``).

    Parameters:
        kp: Proportional gain. Unit `V.s/rad`; required.
        kI: Integral gain. Unit `V/rad`; default `0.0`.
        kd: Derivative gain. Unit `V.s2/rad`; default `0.0`.
        Tf: Derivative filter time constant (0: ideal). Unit `s`; default `0.0`; must be
            non-negative.
        u_max: Upper output limit (none if not given). Unit `V`; default: not given.
        u_min: Lower output limit (none if not given). Unit `V`; default: not given.
        Tt: Anti-windup tracking time constant (default sqrt(Ti Td) or Ti). Unit `s`; default:
            not given; must be positive.
        I_start: Initial value of the integral term. Unit `V`; default `0.0`.
        us_start: Set point at t = 0 for the derivative filter (Tf > 0, derivative on error;
            default: the set-point source's value at t = 0, or 0 when the set point is not an
            explicit source). Unit `rad/s`; default: not given.
        anti_windup: Back-calculation anti-windup when limits are given. Build-time option; one
            of `True`, `False`; default `True`.
        derivative_on: Differentiate the measurement (-u_m) or the error. Build-time option; one
            of `'measurement'`, `'error'`; default `'measurement'`.

    Ports:
        - `u_s` (RealInput, rad/s): setpoint; must be connected.
        - `u_m` (RealInput, rad/s): measurement; must be connected.
        - `y` (RealOutput, V): controller output (limited).
    """

    kp = Parameter(description="proportional gain", unit="V.s/rad")
    kI = Parameter(0.0, "V/rad", "integral gain")
    kd = Parameter(0.0, "V.s2/rad", "derivative gain")
    Tf = Parameter(0.0, "s", "derivative filter time constant (0: ideal)", nonnegative=True)
    u_max = Parameter(None, "V", "upper output limit (none if not given)")
    u_min = Parameter(None, "V", "lower output limit (none if not given)")
    Tt = Parameter(None, "s", "anti-windup tracking time constant (default sqrt(Ti Td) or Ti)",
                   positive=True)
    I_start = Parameter(0.0, "V", "initial value of the integral term")
    us_start = Parameter(None, "rad/s", "set point at t = 0 for the derivative filter (Tf > 0, "
                         "derivative on error; default: the set-point source's value at t = 0, "
                         "or 0 when the set point is not an explicit source)")
    anti_windup = Option(True, "back-calculation anti-windup when limits are given",
                         choices=(True, False))
    derivative_on = Option("measurement", "differentiate the measurement (-u_m) or the error",
                           choices=("measurement", "error"))

    u_s = RealInput("rad/s", "setpoint")
    u_m = RealInput("rad/s", "measurement")
    y = RealOutput("V", "controller output (limited)")

    e = Variable("rad/s", "control error u_s - u_m")
    P = Variable("V", "proportional term kp e")
    I = Variable("V", "integral term", start="I_start", state=2)
    D = Variable("V", "derivative term", start=0.0)
    D_m = Variable("V", "derivative term of the measurement (-kd du_m/dt, filtered)", start=0.0)
    x_s = Variable("rad/s", "set-point filter state, relative to the set point at t = 0 "
                   "(Tf > 0 with derivative on error; 0 otherwise)", start=0.0)
    y_unsat = Variable("V", "output before the limits")

    def build(self):
        kd, tf = _number(self, "kd"), _number(self, "Tf")
        self.has_derivative = kd != 0.0
        if kd is not None:
            _freeze_structure(self, "kd", kd, "without derivative term (kd = 0)"
                              if not self.has_derivative else "with a derivative term (kd != 0)")
        self.filtered = tf != 0.0
        if tf is not None:
            _freeze_structure(self, "Tf", tf, "with an ideal derivative (Tf = 0)"
                              if not self.filtered else "with a derivative filter (Tf > 0)")
        self.limited = self._params["u_max"].given or self._params["u_min"].given

    def check(self):
        """Cross-parameter checks (run when the model is flattened, so errors name the block)."""
        _check_limits(self, "u_max", "u_min")
        if self._params["us_start"].given and not (
                self.derivative_on == "error" and self.filtered and self.has_derivative):
            raise ParameterError(f"{self.describe()}: us_start is the set-point filter's start "
                                 f"value; it is used only with derivative_on='error', kd != 0 "
                                 f"and Tf > 0; remove it")
        if self.limited and self.anti_windup and not self._params["Tt"].given:
            if not self.has_derivative and _number(self, "kp") == 0.0:
                raise ParameterError(f"{self.describe()}: a pure integral controller with limits "
                                     f"needs the anti-windup time constant Tt [s]")

    def check_values(self, values):
        _check_limits(self, "u_max", "u_min", values)

    def unused_parameters(self):
        out = {}
        if not self.has_derivative:
            out.update(dict.fromkeys(("kd", "Tf"), "built without derivative term (kd = 0), "
                                     "which fixes the equations; build the block with kd != 0"))
        elif not self.filtered:
            out["Tf"] = ("built with an ideal derivative (Tf = 0), which fixes the equations; "
                         "build the block with Tf > 0 for a filter")
        if not (self.derivative_on == "error" and self.filtered and self.has_derivative):
            out["us_start"] = ("the set-point filter's start value is used only with "
                               "derivative_on='error', kd != 0 and Tf > 0")
        if not (self.limited and self.anti_windup):
            out["Tt"] = "without limits (u_max, u_min) and anti-windup there is no tracking"
        elif not self._params["Tt"].given:
            out["Tt"] = ("built without Tt, the tracking time is the default (sqrt(Ti Td) or "
                         "Ti); build the block with Tt to set it")
        return out

    def tracking_time(self):
        if self._params["Tt"].given:
            return self.Tt
        if self.has_derivative:
            return ca.sqrt(ca.fabs(self.kd / self.kI))
        return ca.fabs(self.kp / self.kI)

    def saturate(self, u):
        if self._params["u_min"].given:
            u = ca.fmax(u, self.u_min)
        if self._params["u_max"].given:
            u = ca.fmin(u, self.u_max)
        return u

    def setpoint_signal(self):
        """The set point as an explicit function of time: the ``signal()`` of the source block
        whose output is connected (directly or through connections of composite components) to
        ``u_s``, or None (the set point comes from a block with states or inputs)."""
        root = self
        while root._parent is not None:
            root = root._parent
        sets = {}  # connector id -> set of connectors (union of connection pairs)
        for comp in root.walk():
            for a, b in comp._connections:
                merged = sets.get(id(a), {a}) | sets.get(id(b), {b})
                for c in merged:
                    sets[id(c)] = merged
        for c in sets.get(id(self._ports["u_s"]), ()):
            if c.is_signal and c.direction == "output" and isinstance(c.owner, SignalSource):
                return c.owner.signal()
        return None

    def derivative_equations(self):
        """Equations of ``D`` (and of its helpers ``D_m``, ``x_s``; see the class docstring)."""
        if not self.has_derivative:
            return [self.D == 0, self.D_m == 0, self.x_s == 0]
        m_rate = -self.kd * der(self.u_m)
        eqs = [self.Tf * der(self.D_m) + self.D_m == m_rate if self.filtered
               else self.D_m == m_rate]
        if self.derivative_on == "measurement":
            return eqs + [self.x_s == 0, self.D == self.D_m]
        f = self.setpoint_signal()
        if self.filtered:
            s0 = self.us_start if self._params["us_start"].given else (
                0 if f is None else substitute(f, ca.vertcat(time, segment_time), ca.DM([0, 0])))
            ds = self.u_s - s0 - self.x_s  # the set point minus its low-passed value
            return eqs + [self.Tf * der(self.x_s) == ds, self.D == self.D_m + self.kd * ds / self.Tf]
        s_rate = self.kd * (der(f) if f is not None else der(self.u_s))
        return eqs + [self.x_s == 0, self.D == self.D_m + s_rate]

    def equations(self):
        self.check()
        integral = self.kI * self.e
        if self.limited and self.anti_windup:
            integral = integral + (self.y - self.y_unsat) / self.tracking_time()
        return [
            self.e == self.u_s - self.u_m,
            self.P == self.kp * self.e,
            der(self.I) == integral,
            *self.derivative_equations(),
            self.y_unsat == self.P + self.I + self.D,
            self.y == self.saturate(self.y_unsat),
        ]

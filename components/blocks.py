"""Signal blocks (Modelica.Blocks): sources and control blocks.

Sources are explicit functions of time. Discontinuities and kinks sit at declared breakpoints
(``time_events``), where the simulator ends a segment, so every segment is smooth.
"""
from __future__ import annotations

import math

import casadi as ca

from gearlib import (Component, Option, Parameter, RealInput, RealOutput, Variable, der,
                     piecewise, time)


class SignalSource(Component):
    """A block with one output ``y``."""

    y = RealOutput("1", "output signal")


class Constant(SignalSource):
    """``y = k``."""

    k = Parameter(description="constant output value")

    def equations(self):
        return [self.y == self.k]


class Step(SignalSource):
    """``y = offset`` before ``start_time``, ``offset + height`` from it on."""

    height = Parameter(1.0, description="height of the step")
    offset = Parameter(0.0, description="output before the step")
    start_time = Parameter(0.0, "s", "time of the step")

    def equations(self):
        return [self.y == self.offset + piecewise([self.start_time], [0, self.height])]

    def time_events(self):
        return [self.start_time]


class Ramp(SignalSource):
    """Linear ramp of ``height`` over ``duration`` from ``start_time``, on top of ``offset``."""

    height = Parameter(1.0, description="height of the ramp")
    duration = Parameter(description="duration of the ramp", unit="s", positive=True)
    offset = Parameter(0.0, description="output before the ramp")
    start_time = Parameter(0.0, "s", "start of the ramp")

    def equations(self):
        t0, t1 = self.start_time, self.start_time + self.duration
        rising = (time - t0) * self.height / self.duration
        return [self.y == self.offset + piecewise([t0, t1], [0, rising, self.height])]

    def time_events(self):
        return [self.start_time, self.start_time + self.duration]


class Sine(SignalSource):
    """``y = offset + amplitude sin(2 pi f (time - start_time) + phase)`` from ``start_time``."""

    amplitude = Parameter(1.0, description="amplitude")
    f = Parameter(1.0, "Hz", "frequency", nonnegative=True)
    phase = Parameter(0.0, "rad", "phase")
    offset = Parameter(0.0, description="offset")
    start_time = Parameter(0.0, "s", "start time")

    def equations(self):
        s = self.amplitude * ca.sin(2 * math.pi * self.f * (time - self.start_time) + self.phase)
        return [self.y == self.offset + piecewise([self.start_time], [0, s])]

    def time_events(self):
        return [self.start_time]


class TimeTable(SignalSource):
    """Piecewise-linear interpolation of ``(times[i], values[i])``; the first/last value is held
    outside the table. Knot times and values are parameters (``name.times[i]``), so shift
    profiles can be optimised."""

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
        if all(isinstance(v, float) for v in tv) and any(b <= a for a, b in zip(tv, tv[1:])):
            raise ParameterError(f"{self.describe()}: times must be strictly increasing, got {tv}")

    def equations(self):
        ts = ca.vertsplit(self.times)
        vs = ca.vertsplit(self.values)
        pieces = [vs[0]]
        for k in range(len(ts) - 1):
            pieces.append(vs[k] + (vs[k + 1] - vs[k]) * (time - ts[k]) / (ts[k + 1] - ts[k]))
        pieces.append(vs[-1])
        return [self.y == piecewise(ts, pieces)]

    def time_events(self):
        return ca.vertsplit(self.times)

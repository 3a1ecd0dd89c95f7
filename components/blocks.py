"""Signal blocks (Modelica.Blocks): sources and control blocks.

Sources are explicit functions of time. Discontinuities and kinks sit at declared breakpoints
(``time_events``), where the simulator ends a segment, so every segment is smooth.

Control blocks: ``Feedback``, ``Add``, ``Gain``, ``Integrator``, ``Derivative``, ``Limiter`` and
the speed controller ``PID`` (paper Eq. 12b with limits, anti-windup and derivative on
measurement; the reading of the paper's gain units is in ``docs/pid_gains.md``).
"""
from __future__ import annotations

import copy
import math

import casadi as ca

from gearlib import (Component, Option, Parameter, RealInput, RealOutput, Variable, der,
                     piecewise, time)
from gearlib.errors import ParameterError

__all__ = [
    "SignalSource", "Constant", "Step", "Ramp", "Sine", "TimeTable",
    "Feedback", "Add", "Product", "Gain", "Integrator", "Derivative", "Limiter", "PID",
]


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

    def check_values(self, values):
        tv = values["times"]
        if all(v is not None for v in tv) and any(b <= a for a, b in zip(tv, tv[1:])):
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
    """``y = u1 - u2`` (e.g. setpoint minus measurement)."""

    u1 = RealInput("1", "commanded signal")
    u2 = RealInput("1", "feedback signal")
    y = RealOutput("1", "difference u1 - u2")

    def equations(self):
        return [self.y == self.u1 - self.u2]


class Add(Component):
    """``y = k1 u1 + k2 u2``."""

    k1 = Parameter(1.0, "1", "gain of u1")
    k2 = Parameter(1.0, "1", "gain of u2")
    u1 = RealInput("1", "first input")
    u2 = RealInput("1", "second input")
    y = RealOutput("1", "weighted sum")

    def equations(self):
        return [self.y == self.k1 * self.u1 + self.k2 * self.u2]


class Product(Component):
    """``y = u1 u2``."""

    u1 = RealInput("1", "first input")
    u2 = RealInput("1", "second input")
    y = RealOutput("1", "product")

    def equations(self):
        return [self.y == self.u1 * self.u2]


class Gain(Component):
    """``y = k u``."""

    k = Parameter(description="gain", unit="1")
    u = RealInput("1", "input")
    y = RealOutput("1", "output k u")

    def equations(self):
        return [self.y == self.k * self.u]


class Integrator(Component):
    """``der(y) = k u``, ``y(0) = y_start``."""

    k = Parameter(1.0, "1", "integrator gain [unit of y per (unit of u . s)]")
    y_start = Parameter(0.0, "1", "initial output")
    u = RealInput("1", "input")
    y = RealOutput("1", "integral")
    x = Variable("1", "integrator state", start="y_start", state=2)

    def equations(self):
        return [der(self.x) == self.k * self.u, self.y == self.x]


class Derivative(Component):
    """Derivative ``y = k du/dt``, approximated with time constant ``T`` [s].

    ``T > 0``: transfer function ``k s / (T s + 1)`` in state form ``T der(x) = u - x``,
    ``y = k (u - x) / T``, ``x(0) = x_start`` (default 0, as MSL; give the initial input for a
    start without a kick).
    ``T = 0``: ideal ``y = k der(u)``; the input must then be a state of the model or an alias of
    one (a speed sensor on an inertia is), otherwise the reduction reports a structural
    (high-index) error. ``T`` chooses the equations when the block is built.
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
    """``y = min(max(u, u_min), u_max)``; ``u_min`` defaults to ``-u_max``."""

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
      kick (same as ``kd de/dt`` for a constant setpoint); ``derivative_on="error"`` uses
      ``kd de/dt``. Filter ``Tf`` [s]: ``Tf der(D) + D = -kd du_m/dt`` (``kd s / (Tf s + 1)``),
      ``D(0) = 0``; ``Tf = 0`` (default, the paper's form) is the ideal derivative. Either way
      the differentiated input must be a state or an alias of one (a speed sensor on an inertia);
      ``kd = 0`` at construction removes the derivative term (no such requirement).
    - **Integrator start** ``I_start`` [V]: the initial integral term; a steady start at speed
      ``w`` and load torque ``T`` has ``I_start = k_emf w + R T / k_t``.

    Units: speed signals [rad/s], output [V], ``kp`` [V.s/rad], ``kI`` [V/rad], ``kd``
    [V.s2/rad]. The paper's Table II gains are read per rpm of speed error
    (``kp = Q(0.01, "V/rpm")`` etc., see ``docs/pid_gains.md``).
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
                              if not self.filtered else f"with a derivative filter (Tf > 0)")
        self.limited = self._params["u_max"].given or self._params["u_min"].given

    def check(self):
        """Cross-parameter checks (run when the model is flattened, so errors name the block)."""
        _check_limits(self, "u_max", "u_min")
        if self.limited and self.anti_windup and not self._params["Tt"].given:
            if not self.has_derivative and _number(self, "kp") == 0.0:
                raise ParameterError(f"{self.describe()}: a pure integral controller with limits "
                                     f"needs the anti-windup time constant Tt [s]")

    def check_values(self, values):
        _check_limits(self, "u_max", "u_min", values)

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

    def derivative_equation(self):
        if not self.has_derivative:
            return self.D == 0
        src = -self.u_m if self.derivative_on == "measurement" else self.e
        if self.filtered:
            return self.Tf * der(self.D) + self.D == self.kd * der(src)
        return self.D == self.kd * der(src)

    def equations(self):
        self.check()
        integral = self.kI * self.e
        if self.limited and self.anti_windup:
            integral = integral + (self.y - self.y_unsat) / self.tracking_time()
        return [
            self.e == self.u_s - self.u_m,
            self.P == self.kp * self.e,
            der(self.I) == integral,
            self.derivative_equation(),
            self.y_unsat == self.P + self.I + self.D,
            self.y == self.saturate(self.y_unsat),
        ]

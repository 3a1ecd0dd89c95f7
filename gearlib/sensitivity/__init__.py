"""Exact parameter sensitivities of hybrid (stick-slip) simulations.

A run is a chain of smooth segments (one mode each) joined at events. Every segment is a
smooth map ``x(t1) = F(x(t0), c, t0, H)`` (an IDAS solve over ``t = t0 + H tau``), every event
time is either explicit (a breakpoint ``t_b(p)``) or implicit (``g(x(t_e), c, t_e) = 0``), and
every transition is a smooth map of the state before it (the new mode's states are variables of
the old mode, held values are captured). The derivative of any output is therefore the chain
rule through these maps, with

* the event time sensitivity ``dt_e = -(g_x dx + g_c dc) / (dg/dt)`` (implicit function
  theorem), which carries the jump of the dynamics at a moving event, and
* the segment Jacobians: forward, the state and its sensitivity equations in one IDAS solve;
  reverse, CasADi's IDAS adjoint of the segment's integrator. They are valid because no event
  lies inside a segment. Each segment that ends at an event is integrated to where the guard is
  zero on its own re-integrated trajectory, so that state, tangents and guard agree even where
  a Stribeck breakaway or lock-up amplifies the difference between two integrations.

The forward path propagates one tangent per parameter; the adjoint path propagates one
cotangent per output backwards, the exact transpose, so its cost does not grow with the number
of parameters. Outputs (functionals) are: a signal at a time, an integral over a window (an extra
quadrature state), the maximum/minimum over a window (envelope theorem at an interior extremum)
and the time of a crossing of a level (``dt_c = -(dy - dlevel) / (dy/dt)``).

The package, in the order data flows: :mod:`.functionals` (what is differentiated),
:mod:`.pieces` (the recorded segments cut for the sweeps), :mod:`.maps` (a mode's integrators
and Jacobians), :mod:`.problem` and :mod:`.features` (the problem the sweeps read, the times the
functionals are read at), :mod:`.chain` (the chain rule across a piece's end), :mod:`.locate`
(events on a sweep's own trajectory), :mod:`.checks` and :mod:`.composite` (integrations with
other steps; the adjoint's forward Jacobians through transients), :mod:`.sweep` and
:mod:`.reverse` (the two sweeps), :mod:`.analysis` (:class:`Sensitivity`); the command
line is :mod:`gearlib.cli.sensitivity`.
"""

from __future__ import annotations

from .analysis import (ADJOINT_CHECK_TOL, ADJOINT_TRANSIENTS, Sensitivity,
                       plain_scenario_sensitivity, sensitivity)
from .checks import STEP_CHECK_TOL, TWIN_TOL
from .composite import COMPOSITE_STEPS
from .functionals import (Functional, at, crossing, event_time, integral, maximum, minimum,
                          parse)
from .locate import SWEEP_EVENT_TOL

__all__ = ["ADJOINT_CHECK_TOL", "ADJOINT_TRANSIENTS", "COMPOSITE_STEPS", "STEP_CHECK_TOL",
           "SWEEP_EVENT_TOL", "TWIN_TOL", "Functional", "Sensitivity", "at",
           "crossing", "event_time", "integral", "maximum", "minimum", "parse",
           "plain_scenario_sensitivity", "sensitivity"]

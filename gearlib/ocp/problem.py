"""A multi-phase optimal control problem built from a recorded hybrid run.

The run (``sim.run(..., tape=True)`` with the controls at their start values) gives the mode
sequence (its segments, merged where only a breakpoint separates them), the invariant whose
zero ends each phase, the start state and the initial guess of every state. The problem then
frees the phase durations and the controls (model parameters, piecewise linear in time between
the mesh points) and minimises the integral of an expression of signals, subject to every
invariant of each phase's mode, bounds on controls and expressions, phase deadlines and the end
of the run.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import GearlibError, did_you_mean
from ..expressions import evaluate
from .collocation import radau
from .transcription import graded_mesh, junction, mesh_guess, transcribe_phase


@dataclass
class OcpResult:
    """The solution: IPOPT's ``status`` (``success`` when it converged), the objective, each
    phase's mode and end time, and each control's profile ``{name: (times, values)}``."""
    status: str
    success: bool
    iterations: int
    objective: float
    phase_modes: list
    phase_ends: list
    profiles: dict
    wall_s: float
    stats: dict = field(default_factory=dict)


class MultiPhaseProblem:
    """Optimal control of ``sim``'s model on the mode sequence of the taped run ``guess``.

    ``guess`` (a run recorded with ``tape=True``, of this model or of one with the same mode
    elements and variable names, e.g. with the controls as a time table) gives the mode
    sequence, the invariant that ends each phase, the start and the initial guess of every
    state. ``controls``: {parameter name: (lower, upper)}, parameters of ``sim``'s model made
    time-varying; ``control_signals``: {parameter name: signal of ``guess``} that is the
    initial guess of each (default: the parameter's value); ``integrand``: the expression of
    signals whose integral over the run is minimised (e.g. the clutch heat rate
    ``"c.tau*c.w_rel"``); ``path``: {expression: (lower, upper)} at every collocation point;
    ``deadlines``: {phase index: latest end time [s]}; ``intervals``: mesh intervals per phase;
    ``degree``: Radau points per interval; ``graded``: the first and last interval of each
    phase as this fraction of it, the others growing geometrically towards the middle (for
    boundary layers at switches; an even number of intervals; default: equal intervals);
    ``first_phase``: the guess's phase the problem starts with, from the guess's state there
    (the phases before it, e.g. a steady state before an engagement, are kept as they are).
    ``smoothing``: the weight of the sum of squared control steps between mesh points added to
    the objective (objective units per control unit squared; 0: none), which removes the
    directions the objective does not see (a control while its clutch is stuck).
    The last phase ends where the run ends."""

    def __init__(self, sim, guess, controls, integrand, *, control_signals=None, params=None,
                 path=None, deadlines=None, intervals=20, degree=3, first_phase=0,
                 graded=None, smoothing=0.0):
        if getattr(guess, "tape", None) is None:
            raise GearlibError("MultiPhaseProblem needs a guess run recorded with tape=True")
        self.sim, self.res = sim, guess
        self.m = sim.modes
        flat = sim.flat
        for name in controls:
            if name not in flat.param_index:
                raise GearlibError(f"control {name!r}: not a free parameter of the model"
                                   + did_you_mean(name, flat.param_index))
        self.controls = dict(controls)
        self.signals = dict(control_signals or {})
        self.ctrl_idx = [flat.param_index[n] for n in controls]
        self.pv, _ = flat.parameter_values(params)
        gm = guess.tape.sim.modes if guess.tape.sim is not None else self.m
        phases = _phases(guess.tape.segments, gm, self.m)
        if not 0 <= first_phase < len(phases):
            raise GearlibError(f"first_phase {first_phase}: the guess has phases 0 to "
                               f"{len(phases) - 1}")
        self.phases = phases[first_phase:]
        self.integrand = integrand
        self.path = dict(path or {})
        self.deadlines = dict(deadlines or {})
        self.N, self.colloc = int(intervals), radau(degree)
        self.mesh = graded_mesh(self.N, graded) if graded else None
        self.smoothing = float(smoothing)
        self._syms = {v.full_name: v.sym for v in flat.variables}
        seg0 = next(s for s in guess.tape.segments if s.t0 >= self.phases[0]["t0"])
        self._holds0 = _holds(seg0, gm, self.m)

    def _fn(self, dae, text):
        e = evaluate(text, self._lookup, on="casadi")
        return ca.Function("f", dae.args(), [ca.densify(dae.to_mode(ca.SX(e)))])

    def _lookup(self, name):
        if name not in self._syms:
            raise KeyError(f"no signal {name!r}" + did_you_mean(name, self._syms))
        return self._syms[name]

    def control_guess(self, t):
        """The controls' initial guess at time ``t``."""
        return np.array([self.res.at(self.signals[n], t) if n in self.signals
                         else self.pv[i] for n, i in zip(self.controls, self.ctrl_idx,
                                                         strict=True)])

    def _start(self):
        t0 = self.phases[0]["t0"]
        dae = self.m.dae(self.phases[0]["combo"])
        x0 = np.array([self.res.at(n, t0) for n in dae.state_names])
        pv = self.pv.copy()
        pv[self.ctrl_idx] = self.control_guess(t0)
        return x0, np.concatenate([pv, self._holds0]), t0

    def build(self, fix_controls=False):
        """The Opti problem and the phases' variables (``fix_controls``: the controls held at
        their guess, so that the problem only makes the guess consistent)."""
        opti = ca.Opti()
        x0, c0, t_start = self._start()
        x, c, t0 = ca.MX(ca.DM(x0)), ca.MX(ca.DM(c0)), ca.MX(t_start)
        lo = np.array([b[0] for b in self.controls.values()])
        hi = np.array([b[1] for b in self.controls.values()])
        cost, out, fixed = 0, [], []
        for k, phase in enumerate(self.phases):
            dae = self.m.dae(phase["combo"])
            fns = {"ode": dae.fn("ode"), "inv": dae.fn("inv")}
            path = [(self._fn(dae, e), b[0], b[1]) for e, b in self.path.items()]
            guess = mesh_guess(self.res, dae, self.control_guess, phase["t0"], phase["t1"])
            ph = transcribe_phase(opti, dae, fns, self.N, self.colloc, t0, x, c, self.ctrl_idx,
                                  (lo, hi), guess, self._fn(dae, self.integrand), path,
                                  self.mesh, _invariant(dae, phase["event"]))
            if k > 0:  # controls continuous across a junction
                opti.subject_to(ph.U[:, 0] == out[-1].U[:, -1])
            if fix_controls and self.controls:  # added last: the others keep their order
                fixed += [ph.U[:, i] == opti.debug.value(ph.U[:, i], opti.initial())
                          for i in range(1 if k > 0 else 0, self.N + 1)]  # (the first: tied)
            cost = cost + ph.cost
            if self.smoothing and self.controls:
                steps = ph.U[:, 1:] - ph.U[:, :-1]
                cost = cost + self.smoothing * ca.sumsqr(steps)
            t_end = ph.t0 + ph.T
            if k in self.deadlines:
                opti.subject_to(t_end <= self.deadlines[k])
            out.append(ph)
            if k + 1 < len(self.phases):
                nxt = self.phases[k + 1]
                changed = [i for i, (a, b) in enumerate(zip(phase["combo"], nxt["combo"],
                                                            strict=True)) if a != b]
                x, c, cons = junction(self.m, dae, self.m.dae(nxt["combo"]), ph,
                                      _invariant(dae, phase["event"]), changed)
                for con in cons:
                    opti.subject_to(con)
                t0 = t_end
        opti.subject_to(out[-1].t0 + out[-1].T == self.phases[-1]["t1"])
        for con in fixed:
            opti.subject_to(con)
        opti.minimize(cost)
        return opti, out

    def solve(self, max_iter=300, tol=1e-9, print_level=0, consistent_start=False) -> OcpResult:
        """Solve with IPOPT (exact Hessians); returns :class:`OcpResult` (also when IPOPT did not
        converge: its last iterate, ``success`` False). ``consistent_start``: first solve with
        the controls held at their guess (the guess made a consistent collocation trajectory),
        then optimise from there."""
        options = ({"print_time": False, "ipopt.sb": "yes"},
                   {"max_iter": int(max_iter), "tol": tol, "print_level": int(print_level)})
        tic = _time.perf_counter()
        start = None
        if consistent_start:
            first, _ = self.build(fix_controls=True)
            first.minimize(0)
            first.solver("ipopt", *options)
            try:
                start = first.solve().value(first.x)
            except RuntimeError:
                start = first.debug.value(first.x)
        opti, phases = self.build()
        if start is not None:
            opti.set_initial(opti.x, start)
        opti.solver("ipopt", *options)
        try:
            sol = opti.solve()
            val, ok = sol.value, True
        except RuntimeError:
            val, ok = opti.debug.value, False
        wall = _time.perf_counter() - tic
        st = opti.stats()
        ends = [float(val(p.t0 + p.T)) for p in phases]
        profiles = {}
        for k, name in enumerate(self.controls):
            times, values = [], []
            for p in phases:
                t0, T = float(val(p.t0)), float(val(p.T))
                U = np.atleast_2d(val(p.U))
                for i in range(self.N + 1):
                    if times and i == 0:
                        continue  # the junction's value is the phase before's last
                    times.append(t0 + T * p.mesh[i])
                    values.append(float(U[k, i]))
            profiles[name] = (times, values)
        return OcpResult(str(st.get("return_status")), ok and bool(st.get("success")),
                         int(st.get("iter_count", -1)), float(val(opti.f)),
                         [self.m.describe(p["combo"]) for p in self.phases], ends, profiles,
                         wall, dict(st))


def _invariant(dae, event):
    """The index in ``dae``'s invariants of the guess's ending invariant (owner, label)."""
    if event is None:
        return None
    owner, label = event
    for i, (o, lb) in enumerate(zip(dae.inv_owner, dae.inv_labels, strict=True)):
        if dae.manager.elements[o].name == owner and lb == label:
            return i
    raise GearlibError(f"the mode {dae.manager.describe(dae.combo)} has no invariant {label!r} "
                       f"of {owner}")


def _holds(seg, gm, m):
    """The held values at the guess's start, by name, in ``m``'s order."""
    by_name = dict(zip(gm.hold_names, np.asarray(seg.c)[gm.np:], strict=True))
    return np.array([by_name.get(n, 0.0) for n in m.hold_names])


def _phases(segments, gm, m):
    """The phases of a run: consecutive segments in one mode combination merged (a breakpoint
    alone does not switch a mode), each with its combination (in ``m``'s element order, from
    the guess's ``gm``), span and ending invariant as (element, label)."""
    out = []
    for s in segments:
        codes = {el.name: code for el, code in zip(gm.elements, s.combo, strict=True)}
        combo = m.combo(codes)
        event = None
        if s.end[0] == "event":
            dae = gm.dae(s.combo)
            i = s.end[1]
            event = (gm.elements[dae.inv_owner[i]].name, dae.inv_labels[i])
        if out and out[-1]["combo"] == combo:
            out[-1].update(t1=s.t1, event=event)
            continue
        out.append({"combo": combo, "t0": s.t0, "t1": s.t1, "event": event})
    return out

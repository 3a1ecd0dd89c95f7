"""The hybrid simulator: an event loop over per-mode IDAS integrators.

Each mode combination gets its own CasADi IDAS integrator (built on first use, then cached) over
a normalised time ``tau in [0, 1]``, ``t = t0 + H tau``, so one integrator serves segments of any
start and length. Each call integrates a span and returns the solution on ``grid`` samples; the
invariants of the active mode (``g >= 0``) and their time derivatives are evaluated there, a sign
change (or a dip between two samples, from the cubic Hermite interpolant of ``g`` and ``dg/dt``)
brackets the first event, and the event time is refined by re-integrating from the sample before
it to Hermite/secant estimates of the root until ``g`` is zero within its tolerance. A call that
took more internal steps than it has samples is repeated over a shorter span, so no crossing that
IDAS steps over lies unseen between two samples. Spans are chosen so that the samples fall on the
output grid ``t0 + k dt``; the :class:`~gearlib.recorder.Recorder` keeps those, the events and the
breakpoints. The loop then looks for the next consistent mode combination, maps the state and
restarts. Breakpoints of inputs (``time_events``) end segments exactly.

Why not CasADi's built-in event transitions: per-mode DAEs have different dimensions (a stuck
clutch removes a state), which one fixed-structure integrator cannot express, and CasADi 3.8's
event iteration (a Newton projection of the crossing time) can aim behind IDAS's last internal
step, which IDAS rejects (``IDA_ILL_INPUT``): this happens in the Chariot downshift's stick-slip.
Every IDAS call here is a plain smooth problem, which is also what the sensitivity analysis
differentiates (see :mod:`gearlib.sensitivity`).
"""
from __future__ import annotations

import atexit
import contextlib
import math
import os
import sys
import tempfile
import time as _time
from collections import Counter, deque

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import EventBudgetError, ModelError, ParameterError, SimulationError, StructureError
from .component import Hold
from .fastcall import FastFunction
from .flatten import FlatSystem
from . import modesearch
from .modes import ModeManager
from . import idas, jitcache
from .recorder import Recorder
from .samples import Samples
from .results import Event, Results
from .symbolic import DerMarker, lookup


#: IDAS options of every integrator (the simulation's and the sensitivities'), under the user's
#: ``solver_options``. The linear solver is CSparse's sparse LU: CasADi's default, its own sparse
#: Householder QR ('qr'), returns NaN when a column holds an entry whose square is subnormal
#: (e.g. 2 x 2 with 1e-156 below the diagonal; casadi issue #2717), and a Stribeck term
#: exp(-(w/w_stb)^2) far out on the plateau puts such entries into the Jacobian (the fuzz case
#: test_two_clutches_around_a_grounded_inertia_simulate). Measured on the Chariot scenarios: the
#: same speed within noise (0.92-1.08x), switch times within 1e-6 s at rtol 1e-7.
DEFAULT_SOLVER_OPTIONS = {"linear_solver": "csparse"}


#: time events within this fraction of max(1, |t|) of each other are one breakpoint
COINCIDENT = 1e-12


@dataclass
class Segment:
    """One smooth piece of a hybrid trajectory (for the sensitivity analysis).

    The mode ``combo`` holds on ``[t0, t1]``, starting from the state ``x0`` (after the
    transition into it) with constants ``c`` (parameters and held values) and segment time
    ``ts``. ``end`` says what ends it: ``("event", invariant index)``, ``("breakpoint", index into
    the model's time events)`` or ``("final", None)``; ``captured`` lists the mode elements whose
    held values are captured at the transition after it.
    """
    combo: tuple
    t0: float
    t1: float
    x0: np.ndarray
    z0: np.ndarray
    c: np.ndarray
    ts: float
    end: tuple = ("final", None)
    next_combo: tuple = None
    next_ts: float = None
    captured: tuple = ()
    x1: np.ndarray = None  # state at t1, before the transition


@dataclass
class Tape:
    """The segments of one run, with its parameter values and start."""
    pv: np.ndarray
    segments: list = field(default_factory=list)
    breakpoint_exprs: list = field(default_factory=list)  # index -> time-event expression index


class Simulator:
    """Builds a model once and simulates it, possibly many times.

    Parameters
    ----------
    model : Model or FlatSystem
    rtol, atol : IDAS tolerances (``atol`` is scaled by each state's nominal value)
    dt : spacing of the output grid [s]: the results hold a sample at each ``t_start + k dt``,
        both sides of every event and breakpoint, and the end
    grid : guard samples per integrator call (a call spans at most ``grid * dt``; a call of a
        mode with guards that takes more internal steps than this is repeated over a shorter
        span, so the guards are sampled at least as often as IDAS steps)
    dense : keep every guard sample in the results, not only the output grid
    event_tol : relative tolerance of invariants (scaled by their nominal values)
    max_event_rate, event_window : more than ``max_event_rate * event_window`` mode switches
        within ``event_window`` seconds of simulated time is chatter and stops the run (the
        budget grows with the horizon: a steady limit cycle runs as long as asked)
    max_events : a fixed budget of mode switches for the whole run (default: none)
    zeno_window, zeno_count : more than ``zeno_count`` switches within ``zeno_window`` seconds
        is Zeno behaviour (switching at one instant)
    zeno_cycles : an element whose switching cycles (the time from a switch to the next-but-one
        of the same element, compared with the cycle two switches earlier) shrink by at least
        ``zeno_ratio`` ``zeno_cycles`` times in a row
        accumulates geometrically: Zeno behaviour, reported with the extrapolated accumulation
        time (0 disables this check)
    energy : integrate supplied and dissipated energy (for the energy audit)
    solver_options : extra IDAS options (e.g. ``{"max_multistep_order": 2}``), over
        ``DEFAULT_SOLVER_OPTIONS``
    jit : ``'auto'`` (the default, from ``GEARLIB_JIT``): integrators compiled with a C compiler
        are taken from the on-disk cache, the others run on CasADi's virtual machine and are
        compiled in the background for later runs; ``True``/``'on'``: compiled before the run;
        ``False``/``'off'``: never compiled. Results are the same to the bit (see
        :mod:`gearlib.jitcache`).
    """

    def __init__(self, model, *, rtol=1e-8, atol=1e-10, dt=1e-3, grid=200, event_tol=1e-10,
                 max_events=None, max_event_rate=20000.0, event_window=1.0, energy=False,
                 solver_options=None, jit=None,
                 zeno_window=1e-9, zeno_count=200, zeno_cycles=12, zeno_ratio=0.9,
                 max_steps=20000, dense=False):
        self.flat = model if isinstance(model, FlatSystem) else FlatSystem(model)
        self.modes = ModeManager(self.flat)
        self.modes.base()  # structural errors of the mode-independent equations surface here
        self.rtol, self.atol, self.dt, self.grid = rtol, atol, dt, int(grid)
        self.event_tol = event_tol
        self.max_events = None if max_events is None else int(max_events)
        self.max_event_rate, self.event_window = float(max_event_rate), float(event_window)
        if not (self.max_event_rate > 0 and self.event_window > 0):
            raise ModelError(f"max_event_rate = {max_event_rate} and event_window = {event_window}"
                             f" must be positive")
        self.energy = energy
        self.solver_options = {**DEFAULT_SOLVER_OPTIONS, **(solver_options or {})}
        self.jit = jitcache.mode(jit)
        self._jit_dir = jitcache.directory() if self.jit != "off" else None
        self._functions_jit = {}
        if self.jit == "on" and jitcache.compiler() is None:
            raise ModelError("jit='on' compiles with a C compiler, and none was found (gcc or cc "
                             "on PATH, or the CC environment variable); use jit='auto' (compiled "
                             "where a compiler is found) or jit=False")
        if self.jit == "auto" and jitcache.compiler() is None:
            self.jit = "off"
        self.zeno_window, self.zeno_count = zeno_window, zeno_count
        self.zeno_cycles, self.zeno_ratio = int(zeno_cycles), float(zeno_ratio)
        self.max_steps = int(max_steps)
        self.dense = bool(dense)
        self._integrators = {}
        self._outmaps = {}
        self._start_info = None
        self.stats = Counter()

    # ---- public -----------------------------------------------------------------------------
    def run(self, t_end, *, t_start=0.0, params=None, initial_mode=None, initial_state=None,
            dt=None, tape=False) -> Results:
        """Simulate from ``t_start`` to ``t_end``.

        ``params``: {name: value} overrides of free parameters; ``initial_mode``: {component:
        code} to start from (checked for consistency); ``initial_state``: {variable: value}
        overriding start values (e.g. a steady state).
        """
        if not (math.isfinite(t_end) and t_end > t_start):
            raise ModelError(f"t_end = {t_end} must be finite and greater than t_start = {t_start}")
        run = _Run(self, t_start, t_end, params, initial_mode, initial_state, dt or self.dt)
        res = run.execute()
        if tape:
            res.tape = run.tape
        return res

    # ---- integrators ------------------------------------------------------------------------
    def integrator(self, dae, grid=None, max_steps=None):
        """Cached IDAS integrator of a mode with ``grid`` output samples (default: the grid)
        and at most ``max_steps`` internal steps per call (default: ``self.max_steps``)."""
        grid = self.grid if grid is None else grid
        key = (dae.combo, grid) if max_steps is None else (dae.combo, grid, max_steps)
        F = self._integrators.get(key)
        if F is None:
            tic = _time.perf_counter()
            F = self._build_integrator(dae, grid, max_steps)
            self._integrators[key] = F
            self.stats["integrators_built"] += 1
            self.stats["build_s"] += _time.perf_counter() - tic
        return F

    def n_energy(self):
        return 2 if self.energy else 0

    def _build_integrator(self, dae, grid, max_steps=None):
        """IDAS over ``tau in [0, 1]`` with ``t = t0 + H tau``; p = [c; t0; H; ts]
        (:mod:`gearlib.idas`), compiled or from the cache as ``jit`` says
        (:mod:`gearlib.jitcache`)."""
        ne = self.n_energy()
        dae_fn = idas.dae_function(dae, ne, self.modes.c.numel())
        opts = {"reltol": self.rtol, "abstol": self.atol,
                "max_num_steps": self.max_steps if max_steps is None else int(max_steps),
                "calc_ic": True, "disable_internal_warnings": True}
        # CasADi copies 'abstolv' into IDAS's tolerance vector of length nx + nz: it must cover
        # the algebraic unknowns too (a shorter one leaves their tolerances uninitialised)
        sx, sz = self.scales(dae)
        opts["abstolv"] = [float(v) for v in self.atol * np.concatenate([sx, np.ones(ne + 1), sz])]
        opts.update(self.solver_options)
        name = f"mode_{len(self._integrators)}_{grid}"
        with quiet_stderr():
            if self.jit != "off":
                F = self._compiled(name, dae_fn, grid, opts)
                if F is not None:
                    return F
            return idas.build(name, dae_fn, grid, opts)

    def _compiled(self, name, dae_fn, grid, opts):
        """The compiled integrator from the cache, or compiled now (``jit='on'``); None where
        it is queued for the background worker (``auto``) or cannot be compiled here."""
        cc, d = jitcache.compiler(), self._jit_dir
        try:
            k = jitcache.key(dae_fn, grid, opts, cc)
        except TypeError:  # options that do not serialize (a user's object): not cached
            k, d = None, None
        F = jitcache.load(d, k) if d is not None else None
        if F is not None:
            self.stats["integrators_jit_cached"] += 1
            return F
        if self.jit == "on":
            self.stats["integrators_jit_compiled"] += 1
            return jitcache.compile_now(d, k, name, dae_fn, grid, opts, cc)
        if d is not None and cc is not None:
            jitcache.submit(d, k, name, dae_fn, grid, opts, cc)
            self.stats["integrators_jit_queued"] += 1
        return None

    def scales(self, dae):
        """Nominal sizes of a mode's states and algebraic unknowns (at least 1e-12), which
        scale IDAS's absolute tolerance; cached per mode."""
        k = (dae.combo, "scales")
        out = self._outmaps.get(k)
        if out is None:
            sx = np.array([max(abs(float(v.spec.nominal)), 1e-12) for v in dae.state_vars])
            sz = np.array([max(abs(_nominal_of(s)), 1e-12) for s in ca.vertsplit(dae.z)])
            out = self._outmaps[k] = (sx.reshape(-1), sz.reshape(-1))
        return out

    def fast(self, dae, key, columns=1):
        """:class:`FastFunction` of ``dae.fn(key)``, mapped over ``columns`` samples if > 1."""
        k = (dae.combo, key, columns)
        f = self._outmaps.get(k)
        if f is None:
            fn = dae.fn(key)
            if self.jit != "off" and fn.is_a("SXFunction"):
                fn = self._compiled_function(fn)
            f = FastFunction(fn.map(columns) if columns > 1 else fn)
            self._outmaps[k] = f
        return f

    def _compiled_function(self, fn):
        """``fn`` compiled (from the cache, or now with ``jit='on'``), or ``fn`` itself where
        it is queued for the background worker."""
        cache = self._functions_jit
        h = id(fn)
        if h not in cache:
            cc, d = jitcache.compiler(), self._jit_dir
            k = jitcache.function_key(fn, cc)
            F = jitcache.load(d, k) if d is not None else None
            if F is not None:
                self.stats["functions_jit_cached"] += 1
            elif self.jit == "on":
                F = jitcache.compile_function(d, k, fn, cc)
                self.stats["functions_jit_compiled"] += 1
            elif d is not None:
                jitcache.submit_function(d, k, fn, cc)
                self.stats["functions_jit_queued"] += 1
            cache[h] = (fn, F or fn)  # fn kept: its id stays unique while cached
        return cache[h][1]

    def fast_integrator(self, dae, grid=None, max_steps=None):
        grid = self.grid if grid is None else grid
        k = (dae.combo, "integrator", grid, max_steps)
        f = self._outmaps.get(k)
        if f is None:
            f = FastFunction(self.integrator(dae, grid, max_steps))
            self._outmaps[k] = f
        return f

class _Run:
    """State of one simulation run."""

    def __init__(self, sim: Simulator, t0, t1, params, initial_mode, initial_state, dt):
        self.sim = sim
        self.m = sim.modes
        self.flat = sim.flat
        self.t0, self.t1 = float(t0), float(t1)
        self.dt = dt
        self.pv, self.given = self.flat.parameter_values(params)
        self.initial_mode = initial_mode or {}
        self.initial_state = initial_state or {}
        self.rec = Recorder(self.t0, dt, sim.dense)
        self.divisors = [d for d in range(1, sim.grid + 1) if sim.grid % d == 0]
        self.nsteps = 0  # internal steps of the last integrator call
        self.events = []
        self.n_events = 0
        self.recent = deque()
        self.window = deque()  # switch times within the last event_window seconds
        self._why = {}  # combination -> its failing invariants at the last check
        self.switch_count = Counter()
        self.switch_times = {}  # element index -> its last switch times
        tol = sim.event_tol
        self.tol = tol
        self.tape = Tape(self.pv)
        self._seg = None

    # ---- breakpoints ------------------------------------------------------------------------
    def breakpoints(self):
        flat = self.flat
        if not flat.time_events:
            return []
        f = ca.Function("tev", [flat.p], [ca.vertcat(*[te for te, _ in flat.time_events])])
        vals = np.array(f(self.pv)).ravel()
        # time events closer than COINCIDENT (relative) to each other or to the ends of the run
        # are one (a Ramp ending at 0.2 + 0.4 = 0.6000000000000001 and a table point at 0.6):
        # the segment between them would be round-off, its samples duplicates
        out, exprs = [], []
        for v, i in sorted((float(v), i) for i, v in enumerate(vals) if math.isfinite(v)):
            near = COINCIDENT * max(1.0, abs(v))
            if v - self.t0 <= near or self.t1 - v <= near or (out and v - out[-1] <= near):
                continue
            out.append(v)
            exprs.append(i)  # the first time-event expression giving it (its parameter derivative)
        self.tape.breakpoint_exprs = exprs
        return out

    # ---- initial state ----------------------------------------------------------------------
    def start_values(self):
        """Start value of every variable and whether it is fixed."""
        flat = self.flat
        n = len(flat.variables)
        V = np.zeros(n)
        fixed = np.zeros(n, dtype=bool)
        pidx = flat.param_index
        bound = {b[0]: k for k, b in enumerate(flat.bound)}
        bvals = None
        self.start_source = {}  # variable index -> what fixes its start value (for messages)
        for k, v in enumerate(flat.variables):
            st = v.spec.start
            if isinstance(st, str):
                comp = v.owner
                par = comp._params.get(st) if hasattr(comp, "_params") else None
                if par is None:
                    raise ModelError(f"{comp.describe()}: variable {v.name} has start={st!r}, "
                                     f"which is not one of its parameters")
                name = par.full_name
                if name in pidx:
                    i = pidx[name]
                    if self.given[i]:
                        V[k] = self.pv[i]
                        fixed[k] = True
                        self.start_source[k] = name
                elif name in bound:
                    if bvals is None:
                        bvals = np.array(ca.Function("b", [flat.p], [flat.bound_exprs])(self.pv)).ravel()
                    V[k] = bvals[bound[name]]
                    fixed[k] = True
                    self.start_source[k] = name
            elif st is not None:
                V[k] = float(st)
        for name, value in self.initial_state.items():
            k = self._var_index(name)
            V[k] = float(value)
            fixed[k] = True
            self.start_source[k] = f"initial_state[{name!r}]"
        return V, fixed

    def _var_index(self, name):
        try:
            return self.m.var_names.index(name)
        except ValueError:
            raise ModelError(f"initial_state: no variable {name!r} in the model") from None

    def _start_name(self, k, V):
        """``J.w = 5 (from J.w0)``: a fixed start value and where it comes from."""
        v = self.flat.variables[k]
        src = self.start_source.get(k)
        return f"{v.full_name} = {V[k]:.6g}" + (f" (from {src})" if src and src != v.full_name else "")

    def _unfix_hint(self, k):
        src = self.start_source.get(k)
        if src is None:
            return "do not fix that start value"
        return f"remove {src}" if src.startswith("initial_state") else f"leave {src} unset"

    def initial_x(self, dae, V, fixed, c):
        """State of ``dae`` from start values.

        Returns ``(x, None)``, or ``(None, why)`` when fixed start values contradict the rigid
        constraints of ``dae``: two rigidly related variables fixed to disagreeing values, or a
        fixed value of a variable that ``dae`` holds constant (a ``Fixed`` flange, a stuck
        element). ``why`` is ``(message, mode_dependent)``."""
        flat = self.flat
        red = dae.red
        a_b = self._alias_numeric(dae, c)
        x = np.zeros(dae.nx)
        pos = {v.sym.element_hash(): k for k, v in enumerate(dae.state_vars)}
        chosen = {}
        for k, v in enumerate(flat.variables):
            root, _, _ = red.alias_of[v]
            a, b = a_b[k]
            if root is None:
                if fixed[k] and not abs(V[k] - b) <= 1e-9 * (1 + abs(b)):
                    by = red.fixed_by.get(v) or "a rigid constraint"
                    return None, (f"the fixed start value {self._start_name(k, V)} contradicts {by}, "
                                  f"which holds {v.full_name} at {b:.6g}; {self._unfix_hint(k)} "
                                  f"or remove the constraint", " in mode " in by)
                continue
            j = pos.get(root.sym.element_hash())
            if j is None:
                continue
            if fixed[k] and a != 0:
                val = (V[k] - b) / a
                if j in chosen:
                    prev_k, prev = chosen[j]
                    if abs(prev - val) > 1e-9 * (1 + abs(prev)):
                        return None, (f"fixed start values conflict: {self._start_name(prev_k, V)} and "
                                      f"{self._start_name(k, V)} are rigidly related (gear, connection"
                                      f" or stuck element) but disagree; fix only one of them", True)
                else:
                    chosen[j] = (k, val)
        for j, v in enumerate(dae.state_vars):
            if j in chosen:
                x[j] = chosen[j][1]
            else:
                x[j] = V[self.m.var_index[v.sym.element_hash()]]
        return x, None

    def _alias_numeric(self, dae, c):
        key = "alias_ab"
        fn = dae._fns.get(key)
        if fn is None:
            a = [dae.red.alias_of[v][1] for v in self.flat.variables]
            b = [dae.red.alias_of[v][2] for v in self.flat.variables]
            fn = ca.Function("alias_ab", [self.m.c], [ca.vertcat(*a), ca.vertcat(*b)])
            dae._fns[key] = fn
        A, B = fn(c)
        return list(zip(np.array(A).ravel(), np.array(B).ravel()))

    # ---- mode resolution --------------------------------------------------------------------
    def evaluate(self, combo, t, ts, V, holds, x_given=None, entering=None):
        """Check a candidate combination at a switching instant.

        ``entering = (old combination, rates of the held expressions in it, noise band of each
        element's slip there)``: an element that becomes rigid (stuck) must have its held
        quantity at rest, within the event tolerance or the integration noise of its slip (a
        clutch cannot lock while it slips; projecting the state would drop the slip and its
        energy). A strict invariant (a slip's sign) within its noise band is on its boundary:
        its rate decides. Returns (failing element indices, x, z, c)."""
        dae = self.m.dae(combo)
        c = np.concatenate([self.pv, holds])
        self.check_parameters(dae, c)
        x = dae.state_from_values(V) if x_given is None else x_given
        z = dae.consistent_z(x, c, t, ts, dae.z_guess_from_values(V))
        moving = set()
        if entering is not None:
            old, rates, slip_band = entering
            for k, (a, b) in enumerate(zip(old, combo)):
                if b in self.m.holding[k] and a not in self.m.holding[k]:
                    sl = self.m.hold_slices[k]
                    r = rates[sl.start - self.m.np:sl.stop - self.m.np]
                    rest = _LOCK_SLIP * self.tol * self.m.rate_nominal[k] + _ACCEPT * slip_band[k]
                    if not np.all(np.abs(r) <= rest):
                        moving.add(k)
        if not dae.inv.numel():
            self._why[combo] = [(k, "it slips, so it cannot lock") for k in moving]
            return moving, x, z, c
        g, gd = dae.fn("inv")(x, z, c, t, ts)
        g = np.array(g).ravel()
        gd = np.array(gd).ravel()
        tol = self.tol * dae.inv_nominal
        band = _ACCEPT * self.noise_band(dae, x, z, c, t, ts)
        failed = []
        marginal = []
        for i in range(len(g)):
            if not np.isfinite(g[i]):
                failed.append(i)
            elif g[i] > 4.0 * tol[i] + band[i]:
                continue  # clearly inside (events are located at g = -2 tol, so |g| <= 3 tol
                # there, or within the noise band of a slip)
            elif g[i] >= -tol[i] - band[i] and (gd[i] > tol[i] if dae.inv_strict[i]
                                                 else gd[i] >= -tol[i]):
                continue  # on the boundary and moving inside
            elif g[i] >= -tol[i] - band[i] and dae.inv_strict[i]:
                marginal.append(i)  # on the boundary, not clearly moving inside
            else:
                failed.append(i)
        if marginal:
            failed += self.marginal_failures(dae, marginal, x, z, c, t, ts, gd)
        self._why[combo] = [(dae.inv_owner[i], f"{dae.inv_labels[i]} (g = {g[i]:.3g}, dg/dt = "
                             f"{gd[i]:.3g}, tolerance {tol[i]:.3g})") for i in sorted(failed)] + \
            [(k, "it slips, so it cannot lock") for k in moving]
        return {dae.inv_owner[i] for i in failed} | moving, x, z, c

    def marginal_failures(self, dae, idx, x, z, c, t, ts, gd):
        """Those of the strict invariants ``idx`` (on their boundary, with ``dg/dt`` not above
        its tolerance) that do not move inside. A clutch breaking away on its capacity boundary
        starts with a relative acceleration that is zero up to round-off (the torque demand
        exceeds the capacity by the event tolerance): where ``dg/dt`` is zero within its
        round-off (first order in a few ulps of each state and unknown), the sign of
        ``d2g/dt2`` says where the motion goes, as the direction of MSL's startForward/
        startBackward follows the torque that breaks the element away."""
        gdd, J = (np.array(v) for v in dae.fn("inv_marginal")(x, z, c, t, ts))
        gdd = gdd.ravel()
        noise = np.abs(J) @ np.abs(np.concatenate([x, z])) * _ROUNDOFF_ULPS * np.finfo(float).eps
        tol = self.tol * dae.inv_nominal
        return [i for i in idx if not (gd[i] >= -(noise[i] + tol[i]) and gdd[i] > 0)]

    def holds_for(self, combo, old_combo, old_holds, V):
        """Held values: kept for elements whose mode is unchanged, captured for the others."""
        if not self.m.nh:
            return np.zeros(0)
        new = self.m.hold_values(V, self.pv)
        h = np.array(old_holds, dtype=float) if old_holds is not None else new.copy()
        for k, (a, b) in enumerate(zip(combo, old_combo or combo)):
            sl = self.m.hold_slices[k]
            off = slice(sl.start - self.m.np, sl.stop - self.m.np)
            if old_combo is None or a != b:
                h[off] = new[off]
        return h

    def resolve(self, t, ts, V, combo, holds, phase, budget=300, hold_rate=None,
                slip_band=None):
        """A consistent mode combination near ``combo`` (:func:`gearlib.modesearch.search`;
        ``hold_rate``: rates of the held expressions before the switch, see :meth:`evaluate`)."""
        elements = self.m.elements
        start = tuple(combo)
        self._why = {}
        structural = {}  # combination -> why it cannot be formed
        rejected = Counter()  # element -> how often its invariants failed

        def check(C):
            h = self.holds_for(C, start if phase != "initial" else None, holds, V)
            try:
                bad, x, z, c = self.evaluate(C, t, ts, V, h, entering=None if hold_rate is None
                                             else (start, hold_rate, slip_band))
            except StructureError as exc:
                structural[C] = str(exc)
                return {k for k in range(len(C)) if C[k] != start[k]} or set(range(len(C))), None
            rejected.update(bad)
            return bad, (x, z, c, h)

        def order(C, k):
            modeset = elements[k].modeset
            if phase == "initial":
                return modeset.start_order
            succ = list(modeset.modes[C[k]].successors)
            return succ + [c_ for c_ in modeset.start_order if c_ not in succ]

        C, found, tried = modesearch.search(start, check, order, budget)
        if C is not None:
            return (C, *found)
        parts = []
        if rejected:
            parts.append("invariants fail for " + ", ".join(
                f"{elements[k].name} ({n}x)" for k, n in rejected.most_common()))
            parts.append(self.why_rejected(start))
        for C, msg in list(structural.items())[:2]:
            parts.append(f"{self.m.describe(C)} cannot be formed: {msg}")
        raise SimulationError(
            f"no consistent mode at t = {t:.9g} s after trying {tried} combinations starting from "
            f"{self.m.describe(start)}; " + "; ".join(parts), time=t, mode=self.m.describe(start),
            state=self.state_dict(self.last_values()), result=self.results(complete=False, message="no consistent mode"))

    def why_rejected(self, start, n=4):
        """Which invariant failed in which of the combinations checked last (``start`` and up
        to ``n - 1`` others), with its value, rate and tolerance."""
        combos = [start] + [C for C in self._why if C != start][:n - 1]
        out = []
        for C in combos:
            fails = [f"{self.m.elements[k].name}: {text}" for k, text in self._why.get(C, [])]
            if fails:
                out.append(f"in {self.m.describe(C)} " + ", ".join(fails))
        return "; ".join(out)

    def initial(self, t, ts):
        V, fixed = self.start_values()
        # held values (a stuck element's slip angle) from the start values carried through the
        # connections and gears, so that a fixed start angle is not lost by a stuck start
        V_held = (self.m.propagate_start(V, fixed, np.concatenate([self.pv, np.zeros(self.m.nh)]))
                  if self.m.nh else V)
        elements = self.m.elements
        combo = self.m.combo(self.initial_mode)
        # Start values define the physical state; the search only chooses modes. A combination
        # whose rigid constraints contradict fixed start values is inconsistent.
        conflict = None

        def check(C):
            nonlocal conflict
            try:
                dae = self.m.dae(C)
            except StructureError as exc:
                if not elements:
                    raise
                conflict = exc
                return set(range(len(C))), None
            h = self.m.hold_values(V_held, self.pv) if self.m.nh else np.zeros(0)
            c = np.concatenate([self.pv, h])
            self.check_parameters(dae, c)
            x, clash = self.initial_x(dae, V, fixed, c)
            if clash is not None:
                why, by_mode = clash
                conflict = why
                bad = {k for k, code in enumerate(C) if elements[k].modeset.modes[code].equations
                       and any(True for _ in elements[k].holds)} if by_mode else set()
                if not bad:
                    raise ModelError(why)
                if C == combo and self.initial_mode:
                    raise ModelError(f"initial_mode {self.m.describe(C)} is not consistent with "
                                     f"the start values at t = {t:g} s: {why}")
                return bad, None
            Vc = self.values(dae, x, c, t, ts, V)
            bad, x, z, c = self.evaluate(C, t, ts, Vc, h, x_given=x)
            if C == combo and self.initial_mode and bad:
                names = ", ".join(elements[k].name for k in bad)
                raise SimulationError(f"initial_mode is not consistent at t = {t:g} s for {names}",
                                      time=t, mode=self.m.describe(C))
            return bad, (x, z, c, h)

        C, found, _ = modesearch.search(combo, check, lambda C, k: elements[k].modeset.start_order)
        if C is not None:
            return (C, *found)
        if isinstance(conflict, str):
            raise ModelError(f"fixed start values conflict in every consistent mode: {conflict}")
        if isinstance(conflict, StructureError):
            raise conflict
        raise SimulationError(f"no consistent initial mode at t = {t:g} s"
                              + (f": {conflict}" if conflict else ""), time=t)

    def check_parameters(self, dae, c):
        msg = dae.check_parameters(c)
        if msg:
            raise ParameterError(msg)

    def values(self, dae, x, c, t, ts, V_guess=None, z=None):
        """All variable values at a state (z solved if not given)."""
        if z is None or len(z) != dae.nz:
            z = dae.consistent_z(x, c, t, ts, dae.z_guess_from_values(V_guess) if V_guess is not None
                                 else np.zeros(dae.nz))
        return np.array(dae.fn("outputs")(x, z, c, t, ts)).ravel()

    def state_dict(self, V):
        return {n: float(v) for n, v in zip(self.m.var_names, V)}

    # ---- recording --------------------------------------------------------------------------
    def record(self, combo, T, X, Z, c, ts, keep=False):
        """Offer solution samples (times ``T``, states and energy integrals ``X`` as columns) to
        the recorder; ``keep``: an event, breakpoint or the start, always kept."""
        self.rec.add(combo, T, X, Z, c, ts, keep=keep)

    @property
    def blocks(self):
        return self.rec.blocks

    def last_values(self):
        """All variable values at the newest sample (recorded or not)."""
        last = self.rec.last()
        if last is None:
            return np.zeros(len(self.m.var_names))
        combo, t, x, z, c, ts = last
        dae = self.m.dae(combo)
        return np.array(dae.fn("outputs")(x[:dae.nx], z, c, t, ts)).ravel()

    def results(self, complete=True, message=""):
        """The run's :class:`Results`: the kept samples, their signals evaluated on request."""
        self.rec.keep_last()  # the newest sample: the end of the run or the last good state
        flat = self.flat
        names = list(self.m.var_names)
        units = {v.full_name: v.spec.unit for v in flat.variables}
        desc = {v.full_name: v.spec.description for v in flat.variables}
        if self.sim.energy:
            for n, (u, d) in _ENERGY.items():
                names.append(n)
                units[n], desc[n] = u, d
        samples = Samples(self.blocks, self._evaluate, len(self.m.elements))
        return Results(samples.time, samples, names, units, samples.modes,
                       [el.name for el in self.m.elements], self.events, desc,
                       parameters={n: float(v) for (n, _, _, _), v in zip(flat.free, self.pv)},
                       stats=dict(self.sim.stats), complete=complete, message=message)

    def _evaluate(self, combo, cols, pieces):
        """Signal columns ``cols`` (the variables in global order, then the energy audit: stored,
        supplied, dissipated) at the samples of ``pieces`` ``(T, X, Z, c, ts)`` of one mode."""
        B = _BATCH
        dae = self.m.dae(combo)
        nv = len(self.m.var_names)
        Xs = np.hstack([X for _, X, *_ in pieces])
        Ts = np.concatenate([T for T, *_ in pieces])
        Zs = np.hstack([Z for _, _, Z, _, _ in pieces])
        Cs = np.hstack([np.repeat(c[:, None], len(T), axis=1) for T, _, _, c, _ in pieces])
        TSs = np.concatenate([np.full(len(T), ts) for T, _, _, _, ts in pieces])
        args = (Xs[:dae.nx], Zs, Cs, Ts, TSs)
        out = np.empty((len(Ts), len(cols)))
        var = [k for k, j in enumerate(cols) if j < nv]
        if var:
            sel = tuple(cols[k] for k in var)
            key = "outputs" if sel == tuple(range(nv)) else ("outputs", sel)
            out[:, var] = _batched(self.sim.fast(dae, key, B), B, *args)[0]
        for k, j in enumerate(cols):
            if j == nv:
                out[:, k] = _batched(self.sim.fast(dae, "energy", B), B, *args)[0][:, 0]
            elif j > nv:
                out[:, k] = Xs[dae.nx + j - nv - 1]
        return out

    # ---- main loop --------------------------------------------------------------------------
    def execute(self):
        sim = self.sim
        m = self.m
        bps = self.breakpoints()
        pieces = [self.t0] + bps + [self.t1]
        piece = 0
        t = self.t0
        ts = 0.5 * (pieces[0] + pieces[1])
        combo, x, z, c, h = self.initial(t, ts)
        self.current = combo
        dae = m.dae(combo)
        E_int = np.zeros(2)
        ne = sim.n_energy()
        self.record(combo, t, np.concatenate([x, E_int[:ne]]), z, c, ts, keep=True)
        self._seg = Segment(combo, t, None, np.array(x, float), np.array(z, float), np.array(c, float), ts)
        chunk_max = sim.grid * self.dt
        chunk = chunk_max
        h_limit, failures, coarse = math.inf, 0, 0
        t_last_event = None
        while t < self.t1 - 1e-15 * max(1.0, abs(self.t1)):
            seg_end = pieces[piece + 1]
            # aim a little past the extrapolated next event: the chunk after it is wasted work
            t_pred = self.predicted_event(dae, t, x, z, c, ts)
            H = self.aligned_span(t, min(seg_end - t, chunk, h_limit,
                                         max(2.0 * t_pred, 1e-6 * chunk_max)))
            if seg_end - (t + H) < 1e-12 * max(1.0, abs(seg_end)):
                H = seg_end - t
            X0 = np.concatenate([x, E_int[:ne], [0.0]])
            # after a failure, spans are shortened to close in on it; a span that still fails
            # should fail fast, so those calls get a smaller step budget
            recovering = h_limit < chunk_max
            try:
                Xf, Zf = self.integrate(dae, t, H, X0, z, c, ts,
                                        max_steps=min(sim.max_steps, _RETRY_STEPS) if recovering else None)
            except RuntimeError as exc:
                # shorten the span to get as close to the failure as possible, then report
                failures += 1
                if failures > 40 or H < 1e-7 * max(1.0, abs(t)):
                    raise self.integration_error(
                        exc, dae, combo, f"at t = {t:.9g} s (the last good state; no progress "
                        f"beyond t + {H:.3g} s)", t, x, z, c, ts) from None
                h_limit = 0.5 * float(H)
                continue
            if h_limit < math.inf:
                h_limit *= 2.0
            guarded = dae.inv.numel() > 0
            if guarded and self.nsteps > sim.grid and coarse < _COARSE_RETRIES:
                # IDAS stepped more often than the guards were sampled: a crossing could lie
                # unseen between two samples. Integrate a shorter span with denser samples.
                coarse += 1
                sim.stats["coarse_retries"] += 1
                chunk = H * _GUARD_FILL * sim.grid / self.nsteps
                continue
            coarse = 0
            taus = np.linspace(0.0, 1.0, sim.grid + 1)[1:]
            T = t + H * taus
            # t + H * tau can round one unit past the end of the segment: samples never lie
            # beyond a breakpoint (time would run backwards when t snaps to it below)
            np.minimum(T, seg_end, out=T)
            if seg_end - T[-1] <= 1e-12 * max(1.0, abs(seg_end)):
                T[-1] = seg_end
            k, g_prev = self.first_crossing(dae, t, x, z, c, ts, Xf, Zf, T)
            if k is None:
                self.record(combo, T, Xf[:dae.nx + ne], Zf, c, ts)
                x = Xf[:dae.nx, -1]
                z = Zf[:, -1] if dae.nz else z
                E_int = Xf[dae.nx:dae.nx + ne, -1] if ne else E_int
                t = T[-1]
                chunk = min(chunk_max, 4.0 * chunk)
                if guarded and self.nsteps > 0.25 * _GUARD_FILL * sim.grid:
                    chunk = min(chunk, H * _GUARD_FILL * sim.grid / self.nsteps)
                if seg_end < self.t1 and abs(t - seg_end) <= 1e-12 * max(1.0, abs(seg_end)):
                    self.rec.keep_last()  # the inputs may jump here
                    t = seg_end
                    piece += 1
                    ts = 0.5 * (pieces[piece] + pieces[piece + 1])
                    combo, x, z, c, h = self.switch(t, ts, dae, combo, x, z, c, h, E_int,
                                                    phase="breakpoint", end=("breakpoint", piece - 1))
                    dae = m.dae(combo)
                continue
            # an invariant fails inside sample interval k: keep the samples before, locate it
            if k:
                self.record(combo, T[:k], Xf[:dae.nx + ne, :k], Zf[:, :k], c, ts)
            if k == 0:
                ta, Xa, za = t, X0, z
            else:
                ta, Xa, za = T[k - 1], Xf[:, k - 1], (Zf[:, k - 1] if dae.nz else z)
            try:
                found = self.locate(dae, ta, Xa, za, T[k], c, ts)
            except RuntimeError as exc:
                # IDAS fails on a span inside one it has just integrated: report it like any
                # integration failure (never a bare CasADi RuntimeError)
                raise self.integration_error(
                    exc, dae, combo, f"while locating an event between t = {ta:.9g} s (the last "
                    f"good state) and t = {T[k]:.9g} s", ta, Xa[:dae.nx], za, c, ts) from None
            if found is not None and self.survives(dae, combo, found, c, ts, h):
                found = None  # a slip's sign within its noise band, moving back: no event
            if found is None:
                # a suspected dip that is not there: continue from the sample after it
                self.record(combo, T[k], Xf[:dae.nx + ne, k], Zf[:, k], c, ts)
                x = Xf[:dae.nx, k]
                z = Zf[:, k] if dae.nz else z
                E_int = Xf[dae.nx:dae.nx + ne, k] if ne else E_int
                t = T[k]
                continue
            t_e, Xe, z_e, i_inv = found
            x_e = Xe[:dae.nx]
            E_int = Xe[dae.nx:dae.nx + ne] if ne else E_int
            self.record(combo, t_e, Xe[:dae.nx + ne], z_e, c, ts, keep=True)
            if t_last_event is not None:
                chunk = min(chunk_max, max(8.0 * (t_e - t_last_event), 1e-9 * max(1.0, t_e)))
            t_last_event = t = t_e
            combo, x, z, c, h = self.switch(t, ts, dae, combo, x_e, z_e, c, h, E_int,
                                            phase="event", end=("event", i_inv))
            dae = m.dae(combo)
        self._close_segment(self.t1, x, ("final", None), None, None, ())
        return self.results()

    def _close_segment(self, t, x, end, next_combo, next_ts, captured):
        seg = self._seg
        seg.t1, seg.end, seg.next_combo, seg.next_ts = float(t), end, next_combo, next_ts
        seg.captured, seg.x1 = tuple(captured), np.array(x, float)
        self.tape.segments.append(seg)

    def aligned_span(self, t, H):
        """``H`` shortened so that the call's samples fall on every grid point ``t0 + k dt`` it
        passes: from a grid point, a span of ``n dt`` with ``n`` a divisor of the samples per
        call (or ``dt / m``); from between grid points, a span that ends on the next one."""
        dt = self.dt
        r = (t - self.t0) / dt
        i = round(r)
        if abs(r - i) <= _ALIGNED:
            n = H / dt
            if n >= 1.0 - _ALIGNED:
                n = max(d for d in self.divisors if d <= n + _ALIGNED)
                return self.t0 + (i + n) * dt - t
            return dt / math.ceil(1.0 / n - _ALIGNED)
        d = self.t0 + (math.floor(r) + 1) * dt - t
        return d if H >= d else d / math.ceil(d / H - _ALIGNED)

    # ---- integration and event location -----------------------------------------------------
    def integration_error(self, exc, dae, combo, where, t, x, z, c, ts):
        """The SimulationError of an IDAS failure ``exc`` in mode ``combo`` (``where``: when),
        with the solver's reason, the diagnosis at the last good state and the partial results."""
        mode = self.m.describe(combo)
        return SimulationError(
            f"integration failed in mode {mode} {where}: {_sundials_message(exc)}"
            f"{getattr(exc, 'sundials', '')}{self.failure_diagnosis(dae, t, x, z, c, ts)}",
            time=t, mode=mode, state=self.state_dict(self.last_values()),
            result=self.results(False, "integration failed"))

    def failure_diagnosis(self, dae, t, x, z, c, ts):
        """What the last good state of a failed integration says about the cause: algebraic
        equations that have no solution there or are becoming singular, otherwise the state that
        changes fastest relative to its size; and a massless node at a sliding friction element."""
        out = []
        try:
            if dae.nz:
                g, J = (np.array(a) for a in dae.fn("zsolve")(z, np.concatenate([x, c, [t, ts]])))
                g = g.ravel()
                scale = 1.0 + np.max(np.abs(z))
                names = ", ".join(dae.z_names[:6])
                if not np.all(np.isfinite(g)) or np.max(np.abs(g)) > 1e-6 * scale:
                    out.append(f"the algebraic equations for {names} have no solution there "
                               f"(residual {np.max(np.abs(g)):.3g})")
                else:
                    seg = self._seg
                    J0 = np.array(dae.fn("zsolve")(seg.z0, np.concatenate([seg.x0, seg.c, [seg.t0, seg.ts]]))[1])
                    with np.errstate(all="ignore"):
                        cond, cond0 = np.linalg.cond(J), np.linalg.cond(J0)
                    if not np.isfinite(cond) or cond > 1e8 or cond > 30.0 * cond0:
                        out.append(f"the algebraic equations for {names} are becoming singular "
                                   f"(condition number of their Jacobian {cond0:.3g} when the mode "
                                   f"began, {cond:.3g} there): their solution turns back, which "
                                   f"no continuous trajectory can follow")
            if dae.nx and not out:  # no algebraic cause: point at the state that runs away
                xdot = np.array(dae.fn("ode")(x, z, c, t, ts)[0]).ravel()
                nominal = np.array([max(abs(float(v.spec.nominal)), 1e-12) for v in dae.state_vars])
                with np.errstate(all="ignore"):
                    rate = np.abs(xdot) / (np.abs(x) + nominal)
                rate = np.where(np.isfinite(rate), rate, np.inf)
                j = int(np.argmax(rate))
                if rate[j] > 0:
                    out.append(f"the state changing fastest (relative to its size) is "
                               f"{dae.state_names[j]} = {x[j]:.6g} (d/dt = {xdot[j]:.3g} per s)")
        except Exception:  # noqa: BLE001 - a diagnosis must never hide the failure itself
            pass
        # elements not held rigid in this mode (a sliding one's slip speed may be algebraic)
        sliding = {el.name for el, code in zip(self.m.elements, dae.combo)
                   if not any(isinstance(e, Hold) for e in el.modeset.modes[code].equations)}
        notes = [msg for name, msg in getattr(self.flat, "massless_notes", ()) if name in sliding]
        text = ""
        if out:
            text += "; at the last good state " + "; ".join(out)
        if notes and dae.nz:
            text += ". Likely cause: " + " ".join(notes)
        return text

    def integrate(self, dae, t, H, X0, z, c, ts, grid=None, max_steps=None):
        """Integrate ``dae`` from ``t`` over ``H``; returns the states (and z) on the grid."""
        sim = self.sim
        F = sim.fast_integrator(dae, grid, max_steps)
        P = np.concatenate([c, [t, H, ts]])
        try:
            with quiet_stderr() as captured:
                out = F(X0, z if dae.nz else None, P)
        except RuntimeError as exc:
            exc.sundials = captured.text()
            raise
        sim.stats["integrator_calls"] += 1
        self.nsteps = int(F.buf.stats()["nsteps"])
        sim.stats["steps"] += self.nsteps
        Xf = out[0].copy()
        Zf = out[1].copy() if dae.nz else np.zeros((0, Xf.shape[1]))
        if not np.all(np.isfinite(Xf)):
            err = RuntimeError("non-finite state")
            err.sundials = ""
            raise err
        return Xf, Zf

    def inv_values(self, dae, X, Z, c, T, ts):
        """Invariants shifted by their tolerance (``h = g + 2 tol``, positive inside) and their
        time derivatives at the columns of ``X``."""
        n = X.shape[1]
        g, gd = self.sim.fast(dae, "inv", n)(X[:dae.nx, :], Z, c, T, ts)
        shift = (2.0 * self.tol * dae.inv_nominal)[:, None]
        return g + shift, gd.copy()

    def noise_band(self, dae, x, z, c, t, ts):
        """How far each strict invariant (a sliding element's slip sign) may stray below zero
        by integration error alone: first order in IDAS's error tolerance of each state and
        unknown, ``rtol |v| + atol nominal(v)`` (a slip is a difference of two speeds, each
        integrated to that tolerance). Other invariants (torque capacities, normal forces) cross
        at a definite rate and get no band; for them the bound would count the angles' errors,
        which move together, as independent."""
        band = np.zeros(len(dae.inv_strict))
        if not np.any(dae.inv_strict):
            return band
        sim = self.sim
        J = sim.fast(dae, "inv_jac")(x, z, c, t, ts)[0][dae.inv_strict]
        err = sim.rtol * np.abs(np.concatenate([x, z])) + sim.atol * np.concatenate(sim.scales(dae))
        band[dae.inv_strict] = np.abs(J) @ err
        return band

    def first_crossing(self, dae, t, x, z, c, ts, Xf, Zf, T):
        """Index of the sample interval in which the first failure of an invariant begins
        (``None`` if none). A failure is a fall below zero by more than the noise band
        (:meth:`noise_band`), or a dip there between two samples; it begins in the interval
        after the last point at which the failing guards were still at or above zero. A guard
        that dithers about zero within the integration error of the values it is made of (a
        clutch that breaks away with a relative acceleration near zero) and comes back has no
        resolvable crossing."""
        if not dae.inv.numel():
            return None, None
        G, Gd = self.inv_values(dae, Xf, Zf, c, T, ts)
        g0, gd0 = self.inv_values(dae, x.reshape(-1, 1), z.reshape(-1, 1), c, np.array([t]), ts)
        G = np.hstack([g0, G])
        Gd = np.hstack([gd0, Gd])
        tt = np.concatenate([[t], T])
        band = _DETECT * self.noise_band(dae, x, z, c, t, ts)[:, None]
        neg = G[:, 1:] < -band
        dip = _hermite_dips(G + band, Gd, np.diff(tt))
        bad = np.any(neg | dip, axis=0)
        if not np.any(bad):
            return None, None
        k = int(np.argmax(bad))
        # the crossing itself lies after the last point before k at which the failing guards
        # were still at or above zero (a guard in its noise band may have crossed earlier)
        failing = neg[:, k] | dip[:, k]
        above = np.all(G[failing, :k + 1] >= 0, axis=0)
        return (int(np.nonzero(above)[0][-1]) if np.any(above) else k), G

    def survives(self, dae, combo, found, c, ts, h):
        """Whether the mode ``combo`` is still consistent at a located crossing ``found``: a
        strict guard (a slip's sign) that left its noise band but moves back inside."""
        t_e, Xe, z_e, i = found
        if not dae.inv_strict[i]:
            return False
        x_e = Xe[:dae.nx]
        V = np.array(dae.fn("outputs")(x_e, z_e, c, t_e, ts)).ravel()
        bad, _, _, _ = self.evaluate(combo, t_e, ts, V, h, x_given=x_e)
        return not bad

    def locate(self, dae, ta, Xa, za, tb, c, ts, max_iter=60):
        """Time and state where the first invariant reaches zero in ``[ta, tb]``.

        Illinois (modified regula falsi) on the invariant that crosses first; every estimate is
        checked by integrating from the latest point known to be before the event, so all
        evaluations lie on one numerical trajectory. Converged when that invariant is within
        its tolerance of zero, or when the bracket is so short that it changes by less."""
        tol = self.tol * dae.inv_nominal

        def at(t, X, z):
            return self._inv_at(dae, t, X, z, c, ts)

        ha, hda = at(ta, Xa, za)
        Xb, zb = self._step(dae, ta, tb - ta, Xa, za, c, ts)
        hb, hdb = at(tb, Xb, zb)
        early = np.nonzero((ha < 0) & (hb < 0))[0]
        if len(early):  # already below zero at ta, within its noise band: the event is there
            return ta, np.asarray(Xa, dtype=float), np.asarray(za, dtype=float), int(early[0])
        if not np.any(hb < 0):
            # a dip between two samples: look at the minimum of the Hermite interpolant
            tm = ta + (tb - ta) * _hermite_argmin(ha, hda * (tb - ta), hb, hdb * (tb - ta))
            Xm, zm = self._step(dae, ta, tm - ta, Xa, za, c, ts)
            hm, hdm = at(tm, Xm, zm)
            if not np.any(hm < 0):
                return None  # no crossing after all
            tb, Xb, zb, hb, hdb = tm, Xm, zm, hm, hdm
        best = (tb, Xb, zb, int(np.argmin(hb)))
        i, fa, fb, side = None, 0.0, 0.0, 0
        for it in range(max_iter):
            crossing = np.nonzero(hb < 0)[0]
            ts_ = ta + (tb - ta) * ha[crossing] / (ha[crossing] - hb[crossing])
            j = int(crossing[np.argmin(ts_)])
            if j != i:  # (re)start the iteration on the invariant that crosses first
                i, fa, fb, side = j, ha[j], hb[j], 0
            tstar = (ta * fb - tb * fa) / (fb - fa)
            if not (ta < tstar < tb):
                tstar = 0.5 * (ta + tb)
            Xs, zs = self._step(dae, ta, tstar - ta, Xa, za, c, ts)
            hs, hds = at(tstar, Xs, zs)
            if np.any(hs < -tol):
                tb, hb, hdb, best = tstar, hs, hds, (tstar, Xs, zs, i)
                fb = hs[i]
                if side == -1:
                    fa *= 0.5
                side = -1
            elif np.any((hs <= 0.5 * tol) & (hb < 0)):
                return tstar, Xs, zs, i  # a crossing invariant is on the boundary
            else:
                ta, Xa, za, ha = tstar, Xs, zs, hs
                fa = hs[i]
                if side == 1:
                    fb *= 0.5
                side = 1
            # the invariant changes by less than its tolerance across the bracket (not the
            # rate at its end, which is zero at the bottom of a dip), or time cannot resolve it
            if abs(hb[i] - ha[i]) <= tol[i] or tb - ta <= 1e-15 * max(1.0, abs(tb)):
                return best
        raise SimulationError(
            f"could not locate an event in mode {self.m.describe(dae.combo)} between t = {ta:.12g} "
            f"and {tb:.12g} s", time=ta, mode=self.m.describe(dae.combo),
            state=self.state_dict(self.last_values()), result=self.results(False, "event location failed"))

    def _inv_at(self, dae, t, X, z, c, ts):
        h, hd = self.inv_values(dae, np.asarray(X).reshape(-1, 1), np.asarray(z).reshape(-1, 1), c,
                                np.array([t]), ts)
        return h[:, 0], hd[:, 0]

    def predicted_event(self, dae, t, x, z, c, ts):
        """Linear extrapolation of the invariants to their next zero (inf if none approaches)."""
        if not dae.inv.numel():
            return math.inf
        h, hd = self._inv_at(dae, t, x, z, c, ts)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(hd < 0, -h / hd, np.inf)
        return float(np.min(dt)) if len(dt) else math.inf

    def _step(self, dae, t, H, X0, z, c, ts):
        if H <= 0:
            return np.array(X0, dtype=float), np.array(z, dtype=float)
        Xf, Zf = self.integrate(dae, t, H, X0, z, c, ts, grid=1)
        return Xf[:, -1], (Zf[:, -1] if dae.nz else np.zeros(0))

    def switch(self, t, ts, dae, combo, x, z, c, h, E_int, phase, end):
        """Re-resolve the mode at a breakpoint or an event; record the post-switch sample."""
        m = self.m
        ne = self.sim.n_energy()
        # values at the switching instant with the (possibly new) segment time
        Vnow = np.array(dae.fn("outputs")(x, z, c, t, ts)).ravel()
        bad, _, _, _ = self.evaluate(combo, t, ts, Vnow, h, x_given=x)
        if not bad and phase == "breakpoint":
            self.record(combo, t, np.concatenate([x, E_int[:ne]]), z, c, ts, keep=True)  # inputs may jump
            self._close_segment(t, x, end, combo, ts, ())
            self._seg = Segment(combo, t, None, np.array(x, float), np.array(z, float),
                                np.array(c, float), ts)
            return combo, x, z, c, h
        rate = np.array(dae.fn("hold_rate")(x, z, c, t, ts)).ravel() if m.nh else None
        band = np.zeros(len(m.elements))
        if dae.inv.numel():
            for i, b in enumerate(self.noise_band(dae, x, z, c, t, ts)):
                band[dae.inv_owner[i]] = max(band[dae.inv_owner[i]], b)
        new, x2, z2, c2, h2 = self.resolve(t, ts, Vnow, combo, h, phase, hold_rate=rate,
                                           slip_band=band)
        self.record(new, t, np.concatenate([x2, E_int[:ne]]), z2, c2, ts, keep=True)
        self._close_segment(t, x, end, new, ts, [k for k, (a, b) in enumerate(zip(combo, new)) if a != b])
        self._seg = Segment(new, t, None, np.array(x2, float), np.array(z2, float),
                            np.array(c2, float), ts)
        self.current = new
        for k, (a, b) in enumerate(zip(combo, new)):
            if a != b:
                self.events.append(Event(float(t), m.elements[k].name, int(a), int(b)))
                self.check_budget(t, k)
        return new, x2, z2, c2, h2

    def check_budget(self, t, k):
        """Count a mode switch of element ``k``; stop chatter and Zeno behaviour with a clear error."""
        self.n_events += 1
        self.switch_count[k] += 1
        self.recent.append(t)
        while self.recent and t - self.recent[0] > self.sim.zeno_window:
            self.recent.popleft()
        name = self.m.elements[k].name
        nc = self.sim.zeno_cycles
        if nc > 0:
            ts = self.switch_times.setdefault(k, deque(maxlen=nc + 4))
            ts.append(t)
            if len(ts) == nc + 4:
                v = np.array(ts)
                cyc = v[2:] - v[:-2]  # switch to next-but-one switch: one stick-slip cycle
                if np.all(cyc > 0):
                    # cycles of the same phase (they alternate: from a lock, from a breakaway)
                    r = cyc[2:] / cyc[:-2]
                    if np.all(r <= self.sim.zeno_ratio):
                        q = float(np.exp(np.mean(np.log(r))))
                        t_acc = t + cyc[-1] * q / (1.0 - q)
                        raise EventBudgetError(
                            f"Zeno behaviour: the stick-slip cycles of {name} shrink {nc} times in "
                            f"a row (by a factor {q:.3g} per cycle, the last {cyc[-1]:.3g} s) before "
                            f"t = {t:.9g} s; the switches accumulate towards t = {t_acc:.9g} s. "
                            f"Check the friction and normal-force parameters of {name} and what "
                            f"drives it there.", time=t, mode=self.m.describe(self.current),
                            state=self.state_dict(self.last_values()),
                            result=self.results(False, "Zeno"))
        if len(self.recent) > self.sim.zeno_count:
            raise EventBudgetError(
                f"Zeno behaviour: {len(self.recent)} mode switches within {self.sim.zeno_window:g} s "
                f"before t = {t:.9g} s, the last of {name}; the switches accumulate. Check the "
                f"friction and normal-force parameters of {name}.",
                time=t, mode=self.m.describe(self.current), state=self.state_dict(self.last_values()),
                result=self.results(False, "Zeno"))
        sim = self.sim
        window = self.window
        window.append(t)
        while t - window[0] > sim.event_window:
            window.popleft()
        if len(window) > sim.max_event_rate * sim.event_window:
            self.chatter(t, f"{len(window)} mode switches within {sim.event_window:g} s of simulated "
                            f"time (more than max_event_rate = {sim.max_event_rate:g} per s)",
                         "max_event_rate")
        if sim.max_events is not None and self.n_events > sim.max_events:
            self.chatter(t, f"event budget of {sim.max_events} mode switches exhausted", "max_events")

    def chatter(self, t, what, option):
        """Stop the run: the switches of the element that switches most are chatter."""
        top, _ = self.switch_count.most_common(1)[0]
        top_name = self.m.elements[top].name
        times = [e.time for e in self.events if e.component == top_name][-50:]
        raise EventBudgetError(
            f"{what} at t = {t:.9g} s: {top_name} chatters ({self.switch_count[top]} switches, "
            f"the last {len(times)} between {times[0]:.6g} and {times[-1]:.6g} s). Raise {option} "
            f"or check the friction and normal-force parameters of {top_name}.", time=t,
            mode=self.m.describe(self.current), state=self.state_dict(self.last_values()),
            result=self.results(False, "event budget exhausted"))



class _Captured:
    def __init__(self):
        self.data = b""

    def text(self):
        lines = [ln.strip() for ln in self.data.decode(errors="replace").splitlines()
                 if ln.strip() and "experimental" not in ln]
        return (" (" + "; ".join(lines[-2:]) + ")") if lines else ""


_SINK = None


@contextlib.contextmanager
def quiet_stderr():
    """Capture what SUNDIALS/CasADi print on the C-level stderr during a call."""
    cap = _Captured()
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, ValueError, OSError):
        yield cap
        return
    global _SINK
    if _SINK is None:
        _SINK = tempfile.TemporaryFile()  # one for the process, reused by every call
        atexit.register(_SINK.close)
    sys.stderr.flush()
    saved = os.dup(fd)
    _SINK.seek(0)
    _SINK.truncate()
    os.dup2(_SINK.fileno(), fd)
    try:
        yield cap
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        if os.fstat(_SINK.fileno()).st_size:
            _SINK.seek(0)
            cap.data = _SINK.read()


_BATCH = 256
#: the energy audit's signals, after the variables, with units and descriptions
_ENERGY = {"energy.stored": ("J", "stored energy (kinetic, potential, magnetic)"),
           "energy.supplied": ("J", "energy supplied by sources since start"),
           "energy.dissipated": ("J", "energy dissipated since start")}
#: an element may become rigid when its held quantity moves at most this many event tolerances
#: (times its slip-speed nominal): events are located within a few tolerances of the zero
_LOCK_SLIP = 50.0
#: internal step budget of an IDAS call while closing in on a failure
_RETRY_STEPS = 1000
#: the round-off of an invariant's rate is estimated from states moved by this many ulps
_ROUNDOFF_ULPS = 8.0
#: a slip's sign is a crossing when it falls below this many noise bands (Run.noise_band), and
#: a slip within this many bands of zero is at zero for the choice of a mode (the band is a
#: first-order estimate of the integration error; measured excursions of a slip that breaks
#: away with no acceleration reach 2 bands)
_DETECT = 3.0
_ACCEPT = 10.0
#: a time within this fraction of dt of a grid point is on it
_ALIGNED = 1e-6
#: a call of a mode with guards may take at most one internal step per output sample; the next
#: span is sized for this fraction of that
_GUARD_FILL = 0.8
#: at most this many shorter retries in a row of a call that stepped more often than it sampled
_COARSE_RETRIES = 30


def _batched(f, B, *cols):
    """Evaluate a FastFunction mapped over ``B`` columns on arrays with any number of columns;
    returns sample-major arrays (samples x outputs)."""
    cols = [np.atleast_2d(a) if np.ndim(a) > 1 else np.asarray(a, dtype=float)[None, :] for a in cols]
    n = cols[0].shape[1]
    outs = [np.empty((n, r)) for r, _ in f.shapes_out]
    for k0 in range(0, n, B):
        k1 = min(n, k0 + B)
        args = []
        for a in cols:
            blk = a[:, k0:k1]
            if k1 - k0 < B:  # pad the last batch with copies of its last column
                blk = np.hstack([blk, np.repeat(blk[:, -1:], B - (k1 - k0), axis=1)])
            args.append(blk)
        for o, r in zip(outs, f.raw(*args)):
            o[k0:k1] = r[:k1 - k0]
    return outs


def _hermite_dips(G, Gd, dt):
    """For each invariant and sample interval: does the cubic Hermite interpolant of ``g`` (values
    ``G``, derivatives ``Gd`` at the samples, spacing ``dt``) dip below zero although both ends
    are positive? Catches a crossing and return between two samples."""
    g0, g1 = G[:, :-1], G[:, 1:]
    d0, d1 = Gd[:, :-1] * dt, Gd[:, 1:] * dt
    # p(s) = g0 + d0 s + a s^2 + b s^3 on s in [0, 1]
    a = 3 * (g1 - g0) - 2 * d0 - d1
    b = 2 * (g0 - g1) + d0 + d1
    out = np.zeros(g0.shape, dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        # roots of p'(s) = d0 + 2 a s + 3 b s^2
        disc = (2 * a) ** 2 - 12 * b * d0
        sq = np.sqrt(np.maximum(disc, 0))
        for sign in (-1.0, 1.0):
            s = np.where(np.abs(b) > 1e-300, (-2 * a + sign * sq) / (6 * b),
                         np.where(np.abs(a) > 1e-300, -d0 / (2 * a), -1.0))
            inside = (disc >= 0) & (s > 0) & (s < 1)
            p = g0 + d0 * s + a * s ** 2 + b * s ** 3
            out |= inside & (p < 0)
    return out & (g0 > 0) & (g1 > 0)


def _hermite_argmin(h0, d0, h1, d1):
    """Position in (0, 1) of the lowest interior minimum of the cubic Hermite interpolants."""
    best_s, best_p = 0.5, np.inf
    for i in range(len(h0)):
        a = 3 * (h1[i] - h0[i]) - 2 * d0[i] - d1[i]
        b = 2 * (h0[i] - h1[i]) + d0[i] + d1[i]
        for r in np.roots([3 * b, 2 * a, d0[i]]) if abs(b) > 0 else np.roots([2 * a, d0[i]]):
            if abs(r.imag) < 1e-12 and 0 < r.real < 1:
                sr = r.real
                p = h0[i] + d0[i] * sr + a * sr ** 2 + b * sr ** 3
                if p < best_p:
                    best_s, best_p = sr, p
    return best_s


def _nominal_of(sym):
    """Nominal value of a variable or of the derivative symbol of one (1 if unknown)."""
    entry = lookup(sym)
    var = entry.var if isinstance(entry, DerMarker) else entry
    spec = getattr(var, "spec", None)
    try:
        return float(spec.nominal) if spec is not None and spec.nominal else 1.0
    except (TypeError, ValueError):
        return 1.0


def _sundials_message(exc):
    lines = [ln for ln in str(exc).splitlines() if ln.strip()]
    return lines[-1] if lines else repr(exc)


def simulate(model, t_end, *, t_start=0.0, params=None, initial_mode=None, initial_state=None,
             **options) -> Results:
    """Simulate ``model`` from ``t_start`` to ``t_end``; see :class:`Simulator` for options."""
    sim = model if isinstance(model, Simulator) else Simulator(model, **options)
    return sim.run(t_end, t_start=t_start, params=params, initial_mode=initial_mode,
                   initial_state=initial_state)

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
import re
import sys
import tempfile
import time as _time
from collections import Counter
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import EventBudgetError, ModelError, SimulationError, StructureError
from .checks import advise_structure_error
from .diagnosis import failure_diagnosis, sundials_message
from .fastcall import FastFunction
from .flatten import FlatSystem
from .modes import ModeManager
from . import idas, jitcache
from .budget import SwitchBudget
from .guards import Guards, LocateFailure
from .recorder import Recorder
from .start import StartValues
from .transition import ModeChoice, NoConsistentMode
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


@dataclass(frozen=True)
class Segment:
    """One smooth piece of a recorded hybrid trajectory (what the sensitivities differentiate).

    The mode ``combo`` holds on ``[t0, t1]``, starting from the state ``x0`` and unknowns ``z0``
    (after the transition into it) with constants ``c`` (parameters and held values) and
    segment time ``ts``. ``end`` says what ends it: ``("event", invariant index)``,
    ``("breakpoint", index into the run's breakpoints)`` or ``("final", None)``;
    ``next_combo`` and ``next_ts`` are the mode and segment time after it, ``captured`` the mode
    elements whose held values are captured at the transition after it, ``x1`` the state at
    ``t1`` before that transition. Its arrays are read-only.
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
    x1: np.ndarray = None

    def __post_init__(self):
        for a in (self.x0, self.z0, self.c, self.x1):
            if a is not None:
                a.flags.writeable = False


@dataclass(frozen=True)
class _SegmentStart:
    """Where the open segment of a run began (see :class:`Segment`)."""
    combo: tuple
    t0: float
    x0: np.ndarray
    z0: np.ndarray
    c: np.ndarray
    ts: float

    @staticmethod
    def at(combo, t, x, z, c, ts):
        return _SegmentStart(combo, float(t), np.array(x, float), np.array(z, float),
                             np.array(c, float), ts)


@dataclass
class _Cursor:
    """Where the event loop stands: time, mode (and its DAE), states, unknowns, constants, held
    values, energy integrals, the input segment (``pieces``: the run's breakpoints with its ends;
    ``piece``: the current one, ``ts`` its midpoint)."""
    t: float
    combo: tuple
    dae: object
    x: np.ndarray
    z: np.ndarray
    c: np.ndarray
    h: object
    E: np.ndarray
    ts: float
    pieces: list
    piece: int


@dataclass
class _StepControl:
    """The span control of the event loop: the next span (``chunk``, at most ``chunk_max``), the
    limit after an integration failure, the failures and coarse retries so far, the last event."""
    chunk_max: float
    chunk: float = None
    h_limit: float = math.inf
    failures: int = 0
    coarse: int = 0
    t_last_event: float = None

    def __post_init__(self):
        if self.chunk is None:
            self.chunk = self.chunk_max


def breakpoints(flat, pv, t0, t1):
    """The run's breakpoints in ``(t0, t1)``, its time events at the parameter values ``pv``,
    sorted: ``(times, exprs)``, ``exprs[k]`` what gives ``times[k]`` (for its parameter
    derivative): the index of the first time-event expression, or ``(j, n)`` for the ``n``-th
    event of periodic series ``j``. Time events closer than ``COINCIDENT`` (relative) to each
    other or to the ends of the run are one (a Ramp ending at 0.2 + 0.4 = 0.6000000000000001
    and a table point at 0.6): the segment between them would be round-off, its samples
    duplicates."""
    found = []
    if flat.time_events:
        f = ca.Function("tev", [flat.p], [ca.vertcat(*[te for te, _ in flat.time_events])])
        found += [(float(v), i) for i, v in enumerate(np.array(f(pv)).ravel())]
    for j, (first, period) in enumerate(periodic_values(flat, pv)):
        n0 = max(0, math.ceil((t0 - first) / period))
        found += [(first + n * period, (j, n)) for n in range(n0, n0 + 1 + math.ceil(
            max(t1 - max(t0, first), 0.0) / period))]
    out, exprs = [], []
    for v, i in sorted((v, i) for v, i in found if math.isfinite(v)):
        near = COINCIDENT * max(1.0, abs(v))
        if v - t0 <= near or t1 - v <= near or (out and v - out[-1] <= near):
            continue
        out.append(v)
        exprs.append(i)
    return out, exprs


def periodic_values(flat, pv):
    """``(first, period)`` of each periodic event series at the parameter values ``pv``; a
    period that is not positive is an error naming the component."""
    out = []
    for first, period, who in flat.periodic_events:
        f = ca.Function("per", [flat.p], [first, period])
        a, b = (float(v) for v in f(pv))
        if not (math.isfinite(b) and b > 0):
            raise ModelError(f"{who}: its periodic time events need a period > 0, got {b:g} s")
        out.append((a, b))
    return out


@dataclass(frozen=True)
class Tape:
    """What a run recorded for its sensitivities: the parameter values ``pv`` (``given``: which
    were set), the ``initial_state`` items, the segments and, for each breakpoint of the run,
    the index of the time-event expression that gives it."""
    pv: np.ndarray
    segments: tuple
    breakpoint_exprs: tuple
    given: np.ndarray
    initial_state: tuple
    #: the Simulator that made the run
    sim: object = None


class Simulator:
    """Builds a model once and simulates it, possibly many times.

    Args:
        model (Model | FlatSystem): the model.
        rtol: IDAS relative tolerance.
        atol: IDAS absolute tolerance (scaled by each state's nominal value).
        dt: spacing of the output grid [s]: the results hold a sample at each
            ``t_start + k dt``, both sides of every event and breakpoint, and the end.
        grid: guard samples per integrator call (a call spans at most ``grid * dt``; a call of
            a mode with guards that takes more internal steps than this is repeated over a
            shorter span, so the guards are sampled at least as often as IDAS steps).
        dense: keep every guard sample in the results, not only the output grid.
        event_tol: relative tolerance of invariants (scaled by their nominal values).
        max_event_rate: more than ``max_event_rate * event_window`` mode switches within
            ``event_window`` seconds of simulated time is chatter and stops the run (the budget
            grows with the horizon: a steady limit cycle runs as long as asked).
        event_window: the window of ``max_event_rate`` [s].
        max_events: a fixed budget of mode switches for the whole run (default: none).
        zeno_window: more than ``zeno_count`` switches within ``zeno_window`` seconds is Zeno
            behaviour (switching at one instant).
        zeno_count: see ``zeno_window``.
        zeno_cycles: an element whose switching cycles (the time from a switch to the
            next-but-one of the same element, compared with the cycle two switches earlier)
            shrink by at least ``zeno_ratio`` ``zeno_cycles`` times in a row accumulates
            geometrically: Zeno behaviour, reported with the extrapolated accumulation time (0
            disables this check).
        zeno_ratio: see ``zeno_cycles``.
        energy: integrate supplied and dissipated energy (for the energy audit).
        solver_options: extra IDAS options (e.g. ``{"max_multistep_order": 2}``), over
            ``DEFAULT_SOLVER_OPTIONS``.
        jit: ``'auto'`` (the default, from ``GEARLIB_JIT``): integrators compiled with a C
            compiler are taken from the on-disk cache, the others run on CasADi's virtual
            machine and are compiled in the background for later runs; ``True``/``'on'``:
            compiled before the run; ``False``/``'off'``: never compiled. Results are the same
            to the bit (see :mod:`gearlib.jitcache`).
        max_steps: IDAS's maximum number of internal steps per integrator call.
    """

    def __init__(self, model, *, rtol=1e-8, atol=1e-10, dt=1e-3, grid=200, event_tol=1e-10,
                 max_events=None, max_event_rate=20000.0, event_window=1.0, energy=False,
                 solver_options=None, jit=None,
                 zeno_window=1e-9, zeno_count=200, zeno_cycles=12, zeno_ratio=0.9,
                 max_steps=20000, dense=False):
        self.flat = model if isinstance(model, FlatSystem) else FlatSystem(model)
        self.modes = ModeManager(self.flat)
        with self._advised():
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
        with self._advised():
            run = _Run(self, t_start, t_end, params, initial_mode, initial_state, dt or self.dt)
            res = run.execute()
        if tape:
            res.tape = Tape(run.pv, tuple(run.segments), tuple(run.breakpoint_exprs),
                            np.array(run.given), tuple(run.start.initial_state.items()), self)
        return res

    @contextlib.contextmanager
    def _advised(self):
        """A structural error of the reduction with the components' advice appended
        (:func:`gearlib.checks.advise_structure_error`)."""
        try:
            yield
        except StructureError as exc:
            advised = advise_structure_error(self.flat, self.modes, exc)
            if advised is exc:
                raise
            raise advised from exc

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
        rates = (lambda x, z, c, t, ts: dae.fn("energy")(x, z, c, t, ts)[1:3]) if ne else None
        dae_fn = idas.dae_function(dae, self.modes.c.numel(), rates)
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

    def call(self, dae, key, *args):
        """``dae.fn(key)(*args)`` as numpy arrays (copies, shaped as the outputs), evaluated
        through the mode's :class:`FastFunction` (compiled where ``jit`` says)."""
        return [np.array(o) for o in self.fast(dae, key)(*args)]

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

    def evaluate_columns(self, combo, cols, pieces):
        """Signal columns ``cols`` (the variables in global order, then the energy audit: stored,
        supplied, dissipated) at the samples of ``pieces`` ``(T, X, Z, c, ts)`` of one mode."""
        B = _BATCH
        dae = self.modes.dae(combo)
        nv = len(self.modes.var_names)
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
            out[:, var] = _batched(self.fast(dae, key, B), B, *args)[0]
        for k, j in enumerate(cols):
            if j == nv:
                out[:, k] = _batched(self.fast(dae, "energy", B), B, *args)[0][:, 0]
            elif j > nv:
                out[:, k] = Xs[dae.nx + j - nv - 1]
        return out

    def fast_integrator(self, dae, grid=None, max_steps=None):
        """:class:`FastFunction` of :meth:`integrator`."""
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
        self.start = StartValues(self.flat, self.m, self.pv, self.given, initial_state)
        self.rec = Recorder(self.t0, dt, sim.dense, sim.grid)
        self.nsteps = 0  # internal steps of the last integrator call
        self.events = []
        self.budget = SwitchBudget(sim, [el.name for el in self.m.elements])
        self.tol = sim.event_tol
        self.guards = Guards(sim, self.tol)
        self.choice = ModeChoice(self.m, self.pv, self.tol, self.guards)
        self.segments = []  # closed Segments
        self.breakpoint_exprs = []
        self._seg = None  # the open segment's _SegmentStart

    # ---- initial state ----------------------------------------------------------------------
    def resolve(self, t, ts, V, combo, holds, phase, **kw):
        """:meth:`ModeChoice.resolve`, its failure reported with the results so far."""
        try:
            return self.choice.resolve(t, ts, V, combo, holds, phase, **kw)
        except NoConsistentMode as exc:
            raise SimulationError(str(exc), time=exc.t, mode=exc.mode,
                                  state=self.state_dict(self.last_values()),
                                  result=self.results(complete=False, message="no consistent mode")) from None

    def state_dict(self, V):
        return {n: float(v) for n, v in zip(self.m.var_names, V, strict=True)}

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
        return self.sim.call(dae, "outputs", x[:dae.nx], z, c, t, ts)[0].ravel()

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
        samples = Samples(self.blocks, self.sim.evaluate_columns, len(self.m.elements))
        return Results(samples.time, samples, names, units, samples.modes,
                       [el.name for el in self.m.elements], self.events, desc,
                       parameters={n: float(v) for (n, _, _, _), v in zip(flat.free, self.pv,
                                                                         strict=True)},
                       stats=dict(self.sim.stats), complete=complete, message=message,
                       mode_labels={el.name: {c: m.name for c, m in el.modeset.modes.items()}
                                    for el in self.m.elements})

    def execute(self):
        """The event loop: integrate the current mode span by span, and at each located crossing
        or breakpoint switch to the next consistent mode."""
        cur = self._start()
        ctl = _StepControl(self.sim.grid * self.dt)
        while cur.t < self.t1 - 1e-15 * max(1.0, abs(self.t1)):
            span = self._integrate_span(cur, ctl)
            if span is None:
                continue
            T, Xf, Zf, X0, H = span
            k, _ = self.guards.first_crossing(cur.dae, cur.t, cur.x, cur.z, cur.c, cur.ts, Xf, Zf, T)
            if k is None:
                self._accept(cur, ctl, T, Xf, Zf, H)
            else:
                self._crossing(cur, ctl, k, T, Xf, Zf, X0)
        self._close_segment(self.t1, cur.x, ("final", None), None, None, ())
        return self.results()

    def _start(self):
        times, self.breakpoint_exprs = breakpoints(self.flat, self.pv, self.t0, self.t1)
        pieces = [self.t0] + times + [self.t1]
        t, ts = self.t0, 0.5 * (pieces[0] + pieces[1])
        combo, x, z, c, h = self.choice.initial(t, ts, self.start, self.initial_mode)
        self.current = combo
        cur = _Cursor(t, combo, self.m.dae(combo), x, z, c, h, np.zeros(2), ts, pieces, 0)
        self.record(combo, t, np.concatenate([x, cur.E[:self.sim.n_energy()]]), z, c, ts, keep=True)
        self._seg = _SegmentStart.at(combo, t, x, z, c, ts)
        return cur

    def _integrate_span(self, cur, ctl):
        """Integrate the next span from ``cur``: ``(T, Xf, Zf, X0, H)``, or None where it is to be
        tried again shorter (an integration failure, or guards sampled more sparsely than IDAS
        stepped)."""
        sim, dae, t = self.sim, cur.dae, cur.t
        seg_end = cur.pieces[cur.piece + 1]
        # aim a little past the extrapolated next event: the chunk after it is wasted work
        t_pred = self.guards.predicted_event(dae, t, cur.x, cur.z, cur.c, cur.ts)
        H = self.rec.aligned_span(t, min(seg_end - t, ctl.chunk, ctl.h_limit,
                                     max(2.0 * t_pred, 1e-6 * ctl.chunk_max)))
        if seg_end - (t + H) < 1e-12 * max(1.0, abs(seg_end)):
            H = seg_end - t
        X0 = np.concatenate([cur.x, cur.E[:sim.n_energy()], [0.0]])
        # after a failure, spans are shortened to close in on it; a span that still fails
        # should fail fast, so those calls get a smaller step budget
        recovering = ctl.h_limit < ctl.chunk_max
        try:
            Xf, Zf = self.integrate(dae, t, H, X0, cur.z, cur.c, cur.ts,
                                    max_steps=min(sim.max_steps, _RETRY_STEPS) if recovering else None)
        except RuntimeError as exc:
            # shorten the span to get as close to the failure as possible, then report
            ctl.failures += 1
            if ctl.failures > 40 or H < 1e-7 * max(1.0, abs(t)):
                raise self.integration_error(
                    exc, dae, cur.combo, f"at t = {t:.9g} s (the last good state; no progress "
                    f"beyond t + {H:.3g} s)", t, cur.x, cur.z, cur.c, cur.ts) from None
            ctl.h_limit = 0.5 * float(H)
            return None
        if ctl.h_limit < math.inf:
            ctl.h_limit *= 2.0
        if dae.inv.numel() > 0 and self.nsteps > sim.grid and ctl.coarse < _COARSE_RETRIES:
            # IDAS stepped more often than the guards were sampled: a crossing could lie
            # unseen between two samples. Integrate a shorter span with denser samples.
            ctl.coarse += 1
            sim.stats["coarse_retries"] += 1
            ctl.chunk = H * _GUARD_FILL * sim.grid / self.nsteps
            return None
        ctl.coarse = 0
        T = t + H * np.linspace(0.0, 1.0, sim.grid + 1)[1:]
        # t + H * tau can round one unit past the end of the segment: samples never lie
        # beyond a breakpoint (time would run backwards when t snaps to it below)
        np.minimum(T, seg_end, out=T)
        if seg_end - T[-1] <= 1e-12 * max(1.0, abs(seg_end)):
            T[-1] = seg_end
        return T, Xf, Zf, X0, H

    def _accept(self, cur, ctl, T, Xf, Zf, H):
        """No invariant fails in the span: keep it, and switch at a breakpoint at its end."""
        dae, ne, sim = cur.dae, self.sim.n_energy(), self.sim
        self.record(cur.combo, T, Xf[:dae.nx + ne], Zf, cur.c, cur.ts)
        self._move(cur, T[-1], Xf[:, -1], Zf[:, -1] if dae.nz else cur.z)
        ctl.chunk = min(ctl.chunk_max, 4.0 * ctl.chunk)
        if dae.inv.numel() > 0 and self.nsteps > 0.25 * _GUARD_FILL * sim.grid:
            ctl.chunk = min(ctl.chunk, H * _GUARD_FILL * sim.grid / self.nsteps)
        seg_end = cur.pieces[cur.piece + 1]
        if seg_end < self.t1 and abs(cur.t - seg_end) <= 1e-12 * max(1.0, abs(seg_end)):
            self.rec.keep_last()  # the inputs may jump here
            cur.t = seg_end
            cur.piece += 1
            cur.ts = 0.5 * (cur.pieces[cur.piece] + cur.pieces[cur.piece + 1])
            self._switch(cur, cur.x, cur.z, "breakpoint", ("breakpoint", cur.piece - 1))

    def _crossing(self, cur, ctl, k, T, Xf, Zf, X0):
        """An invariant fails inside sample interval ``k``: keep the samples before, locate the
        crossing, and switch there (or go on, where it is a dip that is not there)."""
        dae, ne, combo, c, ts = cur.dae, self.sim.n_energy(), cur.combo, cur.c, cur.ts
        if k:
            self.record(combo, T[:k], Xf[:dae.nx + ne, :k], Zf[:, :k], c, ts)
        if k == 0:
            ta, Xa, za = cur.t, X0, cur.z
        else:
            ta, Xa, za = T[k - 1], Xf[:, k - 1], (Zf[:, k - 1] if dae.nz else cur.z)
        try:
            found = self.locate(dae, ta, Xa, za, T[k], c, ts)
        except RuntimeError as exc:
            # IDAS fails on a span inside one it has just integrated: report it like any
            # integration failure (never a bare CasADi RuntimeError)
            raise self.integration_error(
                exc, dae, combo, f"while locating an event between t = {ta:.9g} s (the last "
                f"good state) and t = {T[k]:.9g} s", ta, Xa[:dae.nx], za, c, ts) from None
        if found is not None and self.choice.survives(dae, combo, found, c, ts, cur.h):
            found = None  # a slip's sign within its noise band, moving back: no event
        if found is None:
            # a suspected dip that is not there: continue from the sample after it
            self.record(combo, T[k], Xf[:dae.nx + ne, k], Zf[:, k], c, ts)
            self._move(cur, T[k], Xf[:, k], Zf[:, k] if dae.nz else cur.z)
            return
        t_e, Xe, z_e, i_inv = found
        self._move(cur, t_e, Xe, cur.z)
        self.record(combo, t_e, Xe[:dae.nx + ne], z_e, c, ts, keep=True)
        if ctl.t_last_event is not None:
            ctl.chunk = min(ctl.chunk_max, max(8.0 * (t_e - ctl.t_last_event), 1e-9 * max(1.0, t_e)))
        ctl.t_last_event = t_e
        self._switch(cur, Xe[:dae.nx], z_e, "event", ("event", i_inv))

    def _move(self, cur, t, X, z):
        """``cur`` to time ``t`` with states and energy integrals ``X`` and unknowns ``z``."""
        nx, ne = cur.dae.nx, self.sim.n_energy()
        cur.t, cur.x, cur.z = t, X[:nx], z
        if ne:
            cur.E = X[nx:nx + ne]

    def _switch(self, cur, x, z, phase, end):
        cur.combo, cur.x, cur.z, cur.c, cur.h = self.switch(
            cur.t, cur.ts, cur.dae, cur.combo, x, z, cur.c, cur.h, cur.E, phase=phase, end=end)
        cur.dae = self.m.dae(cur.combo)

    def _close_segment(self, t, x, end, next_combo, next_ts, captured):
        o = self._seg
        self.segments.append(Segment(o.combo, o.t0, float(t), o.x0, o.z0, o.c, o.ts, end,
                                     next_combo, next_ts, tuple(captured), np.array(x, float)))

    # ---- integration and event location -----------------------------------------------------
    def integration_error(self, exc, dae, combo, where, t, x, z, c, ts):
        """The SimulationError of an IDAS failure ``exc`` in mode ``combo`` (``where``: when),
        with the solver's reason, the diagnosis at the last good state and the partial results."""
        mode = self.m.describe(combo)
        return SimulationError(
            f"integration failed in mode {mode} {where}: {sundials_message(exc)}"
            f"{getattr(exc, 'sundials', '')}"
            f"{failure_diagnosis(self.m, self.flat, dae, t, x, z, c, ts, self._seg)}",
            time=t, mode=mode, state=self.state_dict(self.last_values()),
            result=self.results(False, "integration failed"))

    def integrate(self, dae, t, H, X0, z, c, ts, grid=None, max_steps=None):
        """Integrate ``dae`` from ``t`` over ``H``; returns the states (and z) on the grid."""
        sim = self.sim
        F = sim.fast_integrator(dae, grid, max_steps)
        P = np.concatenate([c, [t, H, ts]])
        try:
            with quiet_stderr() as captured:
                out = F(X0, z if dae.nz else None, P)
        except RuntimeError as exc:
            exc.sundials = captured.text(t, H)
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

    def locate(self, dae, ta, Xa, za, tb, c, ts):
        """The first crossing in ``[ta, tb]`` on this run's trajectory (:meth:`Guards.locate`)."""
        def step(t, H, X, z):
            return self._step(dae, t, H, X, z, c, ts)
        try:
            return self.guards.locate(step, dae, ta, Xa, za, tb, c, ts)
        except LocateFailure as exc:
            mode = self.m.describe(dae.combo)
            raise SimulationError(
                f"could not locate an event in mode {mode} {exc}", time=exc.ta, mode=mode,
                state=self.state_dict(self.last_values()),
                result=self.results(False, "event location failed")) from None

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
        Vnow = self.sim.call(dae, "outputs", x, z, c, t, ts)[0].ravel()
        bad, _, _, _ = self.choice.evaluate(combo, t, ts, Vnow, h, x_given=x)
        if not bad and phase == "breakpoint":
            self.record(combo, t, np.concatenate([x, E_int[:ne]]), z, c, ts, keep=True)  # inputs may jump
            self._close_segment(t, x, end, combo, ts, ())
            self._seg = _SegmentStart.at(combo, t, x, z, c, ts)
            return combo, x, z, c, h
        rate = self.sim.call(dae, "hold_rate", x, z, c, t, ts)[0].ravel() if m.nh else None
        band = np.zeros(len(m.elements))
        if dae.inv.numel():
            for i, b in enumerate(self.guards.noise_band(dae, x, z, c, t, ts)):
                band[dae.inv_owner[i]] = max(band[dae.inv_owner[i]], b)
        new, x2, z2, c2, h2 = self.resolve(t, ts, Vnow, combo, h, phase, hold_rate=rate,
                                           slip_band=band)
        self.record(new, t, np.concatenate([x2, E_int[:ne]]), z2, c2, ts, keep=True)
        changed = [k for k, (a, b) in enumerate(zip(combo, new, strict=True)) if a != b]
        self._close_segment(t, x, end, new, ts, changed)
        self._seg = _SegmentStart.at(new, t, x2, z2, c2, ts)
        self.current = new
        for k, (a, b) in enumerate(zip(combo, new, strict=True)):
            if a != b:
                self.events.append(Event(float(t), m.elements[k].name, int(a), int(b)))
                self.check_budget(t, k)
        return new, x2, z2, c2, h2

    def check_budget(self, t, k):
        """Count a mode switch of element ``k``; stop chatter and Zeno behaviour with a clear
        error (:class:`gearlib.budget.SwitchBudget`)."""
        stop = self.budget.count(t, k)
        if stop is not None:
            message, why = stop
            raise EventBudgetError(message, time=t, mode=self.m.describe(self.current),
                                   state=self.state_dict(self.last_values()),
                                   result=self.results(False, why))


class _Captured:
    def __init__(self):
        self.data = b""

    def text(self, t0=0.0, H=1.0):
        """The solver's last two messages; its times are of the normalised time of a span
        (``t = t0 + H tau``), so they are given as model times."""
        lines = [ln.strip() for ln in self.data.decode(errors="replace").splitlines()
                 if ln.strip() and "experimental" not in ln]
        lines = [re.sub(r"\b[Aa]t t = ([-+0-9.eE]+)",
                        lambda m: f"at t = {t0 + H * float(m.group(1)):.9g} s", ln)
                 for ln in lines[-2:]]
        lines = [re.sub(r",\s*,", ",", ln) for ln in lines]
        return (" (" + "; ".join(lines) + ")") if lines else ""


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
#: internal step budget of an IDAS call while closing in on a failure
_RETRY_STEPS = 1000
#: a time within this fraction of dt of a grid point is on it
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
        for o, r in zip(outs, f.raw(*args), strict=True):
            o[k0:k1] = r[:k1 - k0]
    return outs


def _nominal_of(sym):
    """Nominal value of a variable or of the derivative symbol of one (1 if unknown)."""
    entry = lookup(sym)
    var = entry.var if isinstance(entry, DerMarker) else entry
    spec = getattr(var, "spec", None)
    try:
        return float(spec.nominal) if spec is not None and spec.nominal else 1.0
    except (TypeError, ValueError):
        return 1.0


def simulate(model, t_end, *, t_start=0.0, params=None, initial_mode=None, initial_state=None,
             dt=None, tape=False, **options) -> Results:
    """Simulate ``model`` from ``t_start`` to ``t_end``; see :meth:`Simulator.run` for the run's
    arguments (``tape=True`` records the run for :class:`gearlib.Sensitivity`; the Simulator is
    then ``res.tape.sim``) and :class:`Simulator` for the options."""
    sim = model if isinstance(model, Simulator) else Simulator(model, **options)
    if options and isinstance(model, Simulator):
        raise ModelError(f"simulate: options {sorted(options)} are Simulator options; give them "
                         f"when building the Simulator, or pass the model instead")
    return sim.run(t_end, t_start=t_start, params=params, initial_mode=initial_mode,
                   initial_state=initial_state, dt=dt, tape=tape)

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
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import GearlibError, SimulationError
from .symbolic import segment_time, substitute, time as TIME


# ---- what to differentiate -----------------------------------------------------------------------
@dataclass(frozen=True)
class Functional:
    """An output of a run: ``kind`` is "at", "integral", "max", "min", "crossing" or "event".

    ``signal``: a model variable name or a name in the ``signals`` table passed to
    :func:`sensitivity` (for "event": a mode element, e.g. a clutch); ``t``: time for "at";
    ``a, b``: window; ``level``: the level of a "crossing", or the mode code an "event" switches
    to; ``which``: "first" or "last" crossing or event; ``label``: the key in the result.
    """
    kind: str
    signal: str
    t: float = None
    a: float = None
    b: float = None
    level: object = None
    which: str = "first"
    label: str = None

    @property
    def name(self):
        if self.label:
            return self.label
        if self.kind == "at":
            return f"{self.signal}@{self.t:g}"
        if self.kind == "crossing":
            return f"cross({self.signal}, {self.level})[{self.a:g}:{self.b:g}]"
        if self.kind == "event":
            return f"event({self.signal}->{self.level})[{self.a:g}:{self.b:g}]"
        return f"{self.kind}({self.signal})[{self.a:g}:{self.b:g}]"


def at(signal, t, label=None):
    return Functional("at", signal, t=float(t), label=label)


def integral(signal, a, b, label=None):
    return Functional("integral", signal, a=float(a), b=float(b), label=label)


def maximum(signal, a, b, label=None):
    return Functional("max", signal, a=float(a), b=float(b), label=label)


def minimum(signal, a, b, label=None):
    return Functional("min", signal, a=float(a), b=float(b), label=label)


def crossing(signal, level, a, b, which="first", label=None):
    return Functional("crossing", signal, a=float(a), b=float(b), level=level, which=which,
                      label=label)


def event_time(component, to_mode, a=-math.inf, b=math.inf, which="first", label=None):
    """Time of the first (last) switch of ``component`` into mode ``to_mode`` in ``[a, b]``."""
    return Functional("event", component, a=float(a), b=float(b), level=int(to_mode),
                      which=which, label=label)


def parse(spec):
    """Parse an output spec of the command line.

    ``name@6.0`` (value at a time), ``int:name@3:8`` (integral), ``max:name@3:8``,
    ``min:name@3:8``, ``cross:name@3:8=120`` (first crossing of 120), ``crosslast:...``,
    ``event:clutch_high@3:8=0`` (time of the first switch of clutch_high into mode 0, stuck).
    """
    s = spec.strip()
    kind = "at"
    if ":" in s.split("@")[0]:
        kind, s = s.split(":", 1)
    if "@" not in s:
        raise GearlibError(f"output {spec!r}: expected NAME@TIME or KIND:NAME@A:B (e.g. "
                           f"output_speed_rpm@6.0, int:clutch_power@3:6)")
    name, rest = s.split("@", 1)
    try:
        if kind == "at":
            return at(name, float(rest), label=spec)
        if kind in ("int", "integral"):
            a, b = (float(v) for v in rest.split(":"))
            return integral(name, a, b, label=spec)
        if kind in ("max", "min"):
            a, b = (float(v) for v in rest.split(":"))
            return (maximum if kind == "max" else minimum)(name, a, b, label=spec)
        if kind in ("cross", "crosslast"):
            win, lev = rest.split("=")
            a, b = (float(v) for v in win.split(":"))
            return crossing(name, float(lev), a, b, "last" if kind == "crosslast" else "first",
                            label=spec)
        if kind in ("event", "eventlast"):
            win, lev = rest.split("=")
            a, b = (float(v) for v in win.split(":"))
            return event_time(name, int(lev), a, b, "last" if kind == "eventlast" else "first",
                              label=spec)
    except ValueError:
        pass
    raise GearlibError(f"output {spec!r}: cannot parse (see gearlib sensitivity --help)")


#: more segments with fast unstable transients than this before the last output: the adjoint
#: warns (the Chariot upshift has 2, the downshift's chatter 28)
ADJOINT_TRANSIENTS = 8
#: the adjoint's derivatives agree with a forward directional derivative to this fraction of
#: the gradient's size in relative parameter changes, or they are a warning (and, with the
#: fallback, forward mode's; Sensitivity._verify_adjoint)
ADJOINT_CHECK_TOL = 1e-3
#: step limit of a composite piece's forward Jacobian (see Sensitivity._composite_flow); its
#: pieces take at least 1000 steps (max_step_size 1/1000), the successful ones ~1000-3000
COMPOSITE_STEPS = 20000
#: the sweeps (forward and adjoint) locate each event that starts a fast unstable transient on
#: their own trajectory to this fraction of the simulator's event tolerance, in practice to the
#: guard's round-off (Sensitivity._to_event)
SWEEP_EVENT_TOL = 1e-6
#: the tangents at the end of the first piece after an event into a fast unstable transient
#: are checked against integrations of that piece with other steps: they agree when every
#: column is within STEP_CHECK_TOL of its size (Sensitivity._consensus). Where two others agree
#: and the sweep's own does not, theirs replace it; where no two agree, forward mode carries two
#: sets on to the outputs, and derivatives that differ there by more than TWIN_TOL are a warning
#: with both values (Sensitivity._step_check, _twin_check)
STEP_CHECK_TOL = 1e-2
TWIN_TOL = 1e-2
#: the sensitivity integrators take slip speeds with numeric coefficients as coordinates
#: (_slip_coordinates); measured without them (False), the downshift's first breakaway made
#: the forward tangents depend on the integrator's steps (the moves above)
SLIP_COORDINATES = True


# ---- per-mode derivative functions ---------------------------------------------------------------
def _slip_coordinates(dae):
    """A constant change of coordinates ``y = T x`` for the sensitivity integrators of a mode
    (None: keep ``x``), which makes slip speeds of its slipping elements coordinates.

    Each invariant that is linear in ``x`` with numeric coefficients (``w_rel >= 0`` of a
    slipping clutch between two flanges whose speeds are states) replaces one state of its
    support. The error test then holds that slip speed to ``atol + rtol |w_rel|``; as a
    difference of speeds of ~100 rad/s it was held only to ~``rtol * 100``. Slip speeds with
    parameters in their coefficients (behind a gear, ``w_b - w_a / ratio``) stay differences:
    taken as coordinates too (at the model's parameter values), they made the Chariot
    upshift's adjoint agree with forward mode 5x less well (docs/optimisation.md)."""
    T = np.eye(dae.nx)
    taken = set()  # states already replaced
    for k in range(dae.inv.numel()):
        J = ca.densify(ca.jacobian(dae.inv[k], dae.x))
        if ca.symvar(J):
            continue
        row = np.array(ca.evalf(J)).ravel()
        free = [j for j in np.flatnonzero(row) if j not in taken]
        if not free:
            continue
        piv = max(free, key=lambda j: abs(row[j]))
        trial = T.copy()
        trial[piv] = row
        if np.linalg.cond(trial) < 1e6:  # independent of the rows already taken
            T = trial
            taken.add(piv)
    return T if taken else None


class _ModeMaps:
    """CasADi functions of one mode needed by the chain rule (built on first use)."""

    def __init__(self, sim, dae, signals, integrands):
        self.sim = sim
        self.dae = dae
        m = sim.modes
        self.nx, self.nc = dae.nx, m.c.numel()
        if dae.nz:
            raise GearlibError(f"sensitivities need modes without implicit algebraic variables; "
                               f"mode {m.describe(dae.combo)} has {dae.nz}")
        x, c = dae.x, m.c
        t, ts = TIME, segment_time
        self.nq = len(integrands)
        qexpr = [dae._to_mode(signals(e)) for e in integrands]
        # integrator of [x; q] over tau in [0, 1], p = [c; t0; H; ts]
        X = ca.SX.sym("X", self.nx + self.nq + 1)
        P = ca.SX.sym("P", self.nc + 3)
        tau = ca.SX.sym("tau")
        t0, H = P[self.nc], P[self.nc + 1]
        tt = t0 + H * tau
        # the integrators' states are y = T x (see _slip_coordinates)
        self.T = _slip_coordinates(dae) if SLIP_COORDINATES else None
        if self.T is None:
            xs = X[:self.nx]
        else:
            self.Ti = np.linalg.inv(self.T)
            xs = ca.mtimes(ca.DM(self.Ti), X[:self.nx])
        xdot, _ = dae.fn("ode")(xs, ca.SX(0, 1), P[:self.nc], tt, P[self.nc + 2])
        if self.T is not None:
            xdot = ca.mtimes(ca.DM(self.T), xdot)
        qf = ca.Function("q", [x, c, t, ts], [ca.densify(ca.vertcat(*qexpr)) if qexpr else ca.SX(0, 1)])
        qd = qf(xs, P[:self.nc], tt, P[self.nc + 2])
        ode = ca.densify(ca.vertcat(H * xdot, H * qd, ca.SX(1, 1)))
        rtol = sim.rtol
        opts = {"reltol": rtol, "abstol": rtol * sim.atol / sim.rtol, "max_num_steps": 10 * sim.max_steps,
                "calc_ic": True, "disable_internal_warnings": True,
                "fsens_err_con": True}  # forward sensitivities under the same error control
        opts.update(sim.solver_options)
        from .simulate import quiet_stderr
        with quiet_stderr():
            self.F = ca.integrator("seg", "idas", {"x": X, "p": P, "t": tau, "ode": ode}, 0.0, [1.0], opts)
            # for the pieces next to a fast unstable transient (a Stribeck breakaway or
            # lock-up): at most ~1/1000 of the piece per step (see Sensitivity._split), since
            # BDF underestimates the growth of unstable modes with long steps
            self._opts_fine = dict(opts, max_step_size=1.0 / 1000)
            self.Ff = ca.integrator("seg_fine", "idas", {"x": X, "p": P, "t": tau, "ode": ode}, 0.0,
                                    [1.0], self._opts_fine)
        self._X, self._P, self._tau, self._ode, self._opts = X, P, tau, ode, opts
        self._tan = {}
        self._rev = {}
        # invariants with gradients
        g = dae.inv
        self.inv = ca.Function("invj", [x, c, t, ts],
                               [ca.densify(g), ca.densify(ca.jacobian(g, x)), ca.densify(ca.jacobian(g, c)),
                                ca.densify(ca.jacobian(g, t))]) if g.numel() else None
        self.f = ca.Function("f", [x, c, t, ts], [ca.densify(dae.xdot), ca.densify(qf(x, c, t, ts))])
        # time derivatives of f and of the integrands along the mode's solution
        xd, qv = dae.xdot, qf(x, c, t, ts)
        self.fdot = ca.Function("fdot", [x, c, t, ts], [ca.densify(ca.vertcat(
            ca.mtimes(ca.jacobian(xd, x), xd) + ca.jacobian(xd, t),
            ca.mtimes(ca.jacobian(qv, x), xd) + ca.jacobian(qv, t)))])
        self.fx = ca.Function("fx", [x, c, t, ts], [ca.densify(ca.jacobian(dae.xdot, x))])
        V = dae.V
        self.V = ca.Function("V", [x, c, t, ts], [ca.densify(V), ca.densify(ca.jacobian(V, x)),
                                                 ca.densify(ca.jacobian(V, c)), ca.densify(ca.jacobian(V, t))])
        self._sig = {}
        self.signals = signals

    def signal(self, name):
        """y, dy/dx, dy/dc, dy/dt and the time derivative along the mode's solution."""
        f = self._sig.get(name)
        if f is None:
            dae, m = self.dae, self.sim.modes
            y = dae._to_mode(self.signals(name))
            ydot = dae.time_derivative(y)
            yddot = dae.time_derivative(ydot)
            f = ca.Function("y", [dae.x, m.c, TIME, segment_time],
                            [ca.densify(y), ca.densify(ca.jacobian(y, dae.x)),
                             ca.densify(ca.jacobian(y, m.c)), ca.densify(ca.jacobian(y, TIME)),
                             ca.densify(ydot), ca.densify(yddot)])
            self._sig[name] = f
        return f

    def flow(self, seg, x0, q0, t0, H, idx=None):
        """State [x; q] at t0 + H starting from (x0, q0) at t0; with ``idx``, by the integrator
        that :meth:`reverse` differentiates for those constants (its own steps, so that the
        adjoint follows the trajectory the sweep located the events on)."""
        X0 = np.concatenate([x0, q0, [0.0]])
        P = np.concatenate([seg.c, [t0, H, seg.ts]])
        fine = getattr(seg, "fine", False)
        Y0 = self._to_y(X0)
        if idx is None:
            yf = np.array((self.Ff if fine else self.F)(x0=Y0, p=P)["xf"]).ravel()
        else:
            Fa, _ = self._adjoint(tuple(idx), fine)
            Pi = P[list(idx)]
            yf = np.array(Fa(x0=np.concatenate([Y0, Pi]), p=P)["xf"]).ravel()[:len(X0)]
        xf = self._to_x(yf)
        return xf, X0, P, {"xf": xf, "fine": fine}

    def _to_y(self, X):
        """The integrators' coordinates ``y = T x`` of the state rows of ``X`` (a vector or
        columns; the rows after the state are kept)."""
        return X if self.T is None else self._rows(self.T, X)

    def _to_x(self, Y):
        return Y if self.T is None else self._rows(self.Ti, Y)

    def _rows(self, M, X):
        out = np.array(X, float, copy=True)
        out[:self.nx] = M @ out[:self.nx]
        return out

    def tangent_flow(self, fine, X0, P, dX0, dP, pbar=None, max_steps=None, tol_factor=1.0):
        """End state and tangents ``(X(1), dX(1))`` of one solve of the state together with its
        sensitivity equations ``dS/dtau = ode_X S + ode_P dP``: the tangents belong to exactly
        the trajectory returned, so that an event can be located on it (see
        :meth:`Sensitivity._to_event`).

        ``pbar``: magnitudes of the parameters of the columns. Column ``j`` is integrated as
        ``pbar[j] S[:, j]`` (the equations are linear in S), so that the error test holds
        ``S[:, j]`` to the absolute tolerance ``atol / pbar[j]``, as IDAS's own
        ``IDASensEEtolerances`` does. Held to ``atol`` itself, the tangents w.r.t. a small
        inertia through a long steady phase (where they are round-off) made IDAS resolve the
        shaft oscillations of that round-off, and run out of steps.

        ``tol_factor`` scales both tolerances (the step checks' re-integrations,
        :meth:`Sensitivity._consensus`)."""
        n = dX0.shape[1]
        key = (n, fine, max_steps, tol_factor)
        F = self._tan.get(key)
        if F is None:
            X, P_, tau, ode = self._X, self._P, self._tau, self._ode
            Sx = ca.SX.sym("Sx", X.numel(), n)
            Sp = ca.SX.sym("Sp", P_.numel(), n)
            dode = ca.mtimes(ca.jacobian(ode, X), Sx) + ca.mtimes(ca.jacobian(ode, P_), Sp)
            from .simulate import quiet_stderr
            with quiet_stderr():
                F = ca.integrator("seg_tan", "idas", {
                    "x": ca.vertcat(X, ca.vec(Sx)), "p": ca.vertcat(P_, ca.vec(Sp)), "t": tau,
                    "ode": ca.densify(ca.vertcat(ode, ca.vec(dode)))}, 0.0, [1.0],
                    dict(self._opts_fine if fine else self._opts,
                         **({"max_num_steps": max_steps} if max_steps else {}),
                         reltol=self._opts["reltol"] * tol_factor,
                         abstol=self._opts["abstol"] * tol_factor))
            self._tan[key] = F
        sc = np.ones(n) if pbar is None else np.asarray(pbar, float)
        nX = len(X0)
        r = F(x0=np.concatenate([self._to_y(X0), (self._to_y(dX0) * sc).ravel(order="F")]),
              p=np.concatenate([P, (np.asarray(dP, float) * sc).ravel(order="F")]))
        xf = np.array(r["xf"]).ravel()
        return self._to_x(xf[:nX]), self._to_x(xf[nX:].reshape((nX, n), order="F") / sc)

    def growth_rate(self, x, c, t, ts):
        """Largest real part of the eigenvalues of df/dx (> 0: an unstable transient)."""
        J = np.array(self.fx(x, c, t, ts))
        if not J.size or not np.all(np.isfinite(J)):
            return 0.0
        return float(np.max(np.linalg.eigvals(J).real))

    def _adjoint(self, idx, fine):
        """The segment integrator with the constants ``idx`` as constant states, and its
        reverse derivative (cached)."""
        Fr = self._rev.get((idx, fine))
        if Fr is None:
            X, P_, tau, ode = self._X, self._P, self._tau, self._ode
            Pc = ca.SX.sym("Pc", len(idx))
            Pfull = ca.vertcat(*[Pc[idx.index(k)] if k in idx else P_[k] for k in range(P_.numel())])
            ode_a = ca.vertcat(substitute(ode, P_, Pfull), ca.SX.zeros(len(idx)))
            from .simulate import quiet_stderr
            opts = self._opts_fine if fine else self._opts
            with quiet_stderr():
                Fa = ca.integrator("seg_adj", "idas", {"x": ca.vertcat(X, Pc), "p": P_, "t": tau,
                                                        "ode": ca.densify(ode_a)}, 0.0, [1.0], opts)
            Fr = (Fa, Fa.reverse(1))
            self._rev[(idx, fine)] = Fr
        return Fr

    def reverse(self, X0, P, out, adj_xf, idx):
        """Adjoint of the flow: (d x0, d p) for the cotangent ``adj_xf`` of the end state; only
        the entries ``idx`` of p are computed (the others are returned as zero).

        The constants in ``idx`` are carried as constant states of the adjoint integrator: IDAS
        then integrates their adjoints with the adjoint state, under error control (its
        backward quadratures for adj_p are not, and were off by ~10 % in tests)."""
        idx = tuple(idx)
        fine = bool(out.get("fine", False)) if isinstance(out, dict) else False
        Fa, R = self._adjoint(idx, fine)
        Pi = np.asarray(P)[list(idx)]
        Xa0 = np.concatenate([self._to_y(X0), Pi])
        xf = np.concatenate([self._to_y(np.array(out["xf"]).ravel()), Pi])
        # cotangents transform with the inverse transpose
        adj_y = adj_xf if self.T is None else self._rows(self.Ti.T, adj_xf)
        r = R(x0=Xa0, p=P, out_xf=xf, adj2_xf=np.concatenate([adj_y, np.zeros(len(idx))]))
        a = np.array(r["adj2_x0"]).ravel()
        pb = np.zeros(len(P))
        pb[list(idx)] = a[len(X0):]
        ax = a[:len(X0)]
        return (ax if self.T is None else self._rows(self.T.T, ax)), pb


# ---- the chain rule ------------------------------------------------------------------------------
@dataclass
class _Node:
    """Primal quantities of one segment, kept by the forward sweep for the adjoint."""
    seg: object
    maps: _ModeMaps
    X0: np.ndarray = None
    P: np.ndarray = None
    out: object = None
    x_end: np.ndarray = None
    kind: str = "final"
    ginfo: object = None  # event: (g_x, g_c, dg/dt); breakpoint: d t_b / d c
    trans: tuple = None  # (V_x, V_c, V_t, f_end, V, selection) of the transition after it
    probes: list = field(default_factory=list)  # (functional index, sign, t, X0, P, out, x_t)
    comp: tuple = None  # adjoint, composite piece: (d [x; q; tau](end) / d columns, d c / d columns)


class Sensitivity:
    """Forward and adjoint derivatives of functionals of one recorded run.

    ``results``: a run made with ``sim.run(..., tape=True)``; ``wrt``: free-parameter names;
    ``signals``: callable ``name -> SX expression of model variable symbols`` for derived
    signals (None for plain variable names); ``x0_jacobian``: optional ``(nx, n_wrt)`` derivative
    of the first segment's start state (e.g. of a steady state, see
    :func:`gearlib.steady.steady_state_jacobian`); without it the start state depends on the
    parameters through fixed start values only.
    """

    def __init__(self, sim, results, functionals, wrt, signals=None, x0_jacobian=None):
        if getattr(results, "tape", None) is None:
            raise GearlibError("sensitivities need a run recorded with sim.run(..., tape=True)")
        self.sim = sim
        self.res = results
        self.tape = results.tape
        self.f = list(functionals)
        flat = sim.flat
        self.wrt = list(wrt)
        for w in self.wrt:
            if w not in flat.param_index:
                raise GearlibError(f"--wrt {w!r}: not a free parameter of the model" +
                                   _hint(w, flat.param_index))
        self.iw = [flat.param_index[w] for w in self.wrt]
        # parameter magnitudes (tangent tolerances)
        self._pbar = _sizes(np.asarray(self.tape.pv, float).ravel()[self.iw])
        names = {v.full_name: v.sym for v in flat.variables}

        def sig(name):
            if signals is not None:
                e = signals(name)
                if e is not None:
                    return ca.SX(e)
            if name in names:
                return names[name]
            raise GearlibError(f"unknown signal {name!r} (a model variable or a signal of the "
                               f"scenario)" + _hint(name, names))

        self.sig = sig
        self._signals_key = id(signals) if signals is not None else None
        self.integrands = sorted({fi.signal for fi in self.f if fi.kind == "integral"})
        self._maps = {}
        self.x0_jacobian = x0_jacobian
        self.np = flat.p.numel()
        m = sim.modes
        self.nc = m.c.numel()
        hold = m.hold_fn(m.var_syms, flat.p)
        self.hold_jac = ca.Function("hj", [m.var_syms, flat.p],
                                    [ca.densify(ca.jacobian(hold, m.var_syms)),
                                     ca.densify(ca.jacobian(hold, flat.p))])
        te = ca.vertcat(*[e for e, _ in flat.time_events]) if flat.time_events else ca.SX(0, 1)
        self.tev_jac = ca.Function("tj", [flat.p], [ca.densify(ca.jacobian(te, flat.p))])
        self.segments = self._split(self.tape.segments)
        self._samples = {}  # signals on the recorded samples (_sampled)
        self.times = [self._feature_time(fi) for fi in self.f]
        # extrema that sit on an event or a breakpoint (a kink): their time moves with it
        self.kinks = {k for k, fi in enumerate(self.f)
                      if fi.kind in ("max", "min") and self._on_switch(self.times[k])}

    def maps(self, combo):
        # cached on the simulator per (mode, integrands, signal table)
        cache = self.sim.__dict__.setdefault("_sens_maps", {})
        key = (combo, tuple(self.integrands), self._signals_key)
        mp = cache.get(key)
        if mp is None:
            mp = _ModeMaps(self.sim, self.sim.modes.dae(combo), self.sig, self.integrands)
            cache[key] = mp
        mp.signals = self.sig
        return mp

    def _split(self, segments):
        """Cut segments at integral window edges, and off their ends where a fast unstable
        transient sits (fixed times: identity transitions); the latter pieces are integrated
        with short steps (``fine``)."""
        cuts = sorted({t for fi in self.f if fi.kind == "integral" for t in (fi.a, fi.b)})
        out = []
        for s in segments:
            inner = {t: False for t in cuts if s.t0 < t < s.t1}
            fine_lo = fine_hi = None
            whole_fine = False
            transient = False  # a growth of e or more within the segment
            mp = self.maps(s.combo)
            H = s.t1 - s.t0
            for end, x in (("lo", self._after_start(s, mp)), ("hi", self._before_event(s, mp))):
                if x is None or not len(x):
                    continue
                lam = mp.growth_rate(x, s.c, s.t0 if end == "lo" else s.t1, s.ts)
                if not lam > 0:
                    continue
                transient = transient or lam * H > 1.0
                # graded pieces at distances 300/lam, 3000/lam, ... from the end (up to a third
                # of the segment), each integrated with steps of ~1/1000 of its length (~0.3, 3,
                # 30, ... / lam): the growth rate falls off with the distance from the transient
                for k in range(8):
                    d = 300.0 * 10 ** k / lam
                    if d >= H / 3:
                        if k == 0 and 3000.0 / lam >= H:  # short segment: all of it
                            whole_fine = True
                        break
                    inner[s.t0 + d if end == "lo" else s.t1 - d] = True
                    if end == "lo":
                        fine_lo = s.t0 + d
                    else:
                        fine_hi = s.t1 - d
            bounds = [s.t0] + sorted(inner) + [s.t1]
            for k, (a, b) in enumerate(zip(bounds, bounds[1:])):
                last = k == len(bounds) - 2
                piece = _copy_segment(s, a, b, s.end if last else ("split", None),
                                      s.next_combo if last else s.combo,
                                      s.next_ts if last else s.ts, s.captured if last else ())
                piece.fine = whole_fine or (fine_lo is not None and b <= fine_lo) or \
                    (fine_hi is not None and a >= fine_hi)
                piece.x1 = s.x1 if (last and len(bounds) == 2) else None
                # a whole segment restarts from its recorded start after a breakpoint (a fixed
                # time); after a located event, and for the later pieces of a split segment, the
                # sweep continues from its own state (see _forward_sweep)
                piece.restart = len(bounds) == 2
                piece.rec_c = s.c  # the recorded constants: a sweep overwrites c where it continues
                piece.seg_t0 = s.t0
                piece.transient = transient
                piece.into_transient = False
                out.append(piece)
        for a, b in zip(out, out[1:]):  # an event that starts a fast unstable transient
            a.into_transient = a.end[0] == "event" and b.transient
        return out

    def _after_start(self, s, mp):
        """The start state of ``s`` nudged off the boundary of the invariants it starts on (a
        sliding element starts at zero slip, where its friction law is continued flat), to
        read the growth rate of a breakaway transient."""
        x = np.array(s.x0, float)
        if mp.inv is None or not len(x):
            return x
        g, gx, _, _ = (np.array(v) for v in mp.inv(x, s.c, s.t0, s.ts))
        g = np.ravel(g)
        tol = self.sim.event_tol * self.sim.modes.dae(s.combo).inv_nominal
        for i in np.nonzero(np.abs(g) < 100 * tol)[0]:
            n2 = float(gx[i] @ gx[i])
            if n2 > 0:
                x = x + gx[i] * (100 * tol[i] - g[i]) / n2
        return x

    def _before_event(self, s, mp):
        """The end state of ``s`` stepped back along the trajectory to just inside the mode:
        events are located slightly past the boundary, where a friction law is already
        continued flat, and the growth rate of the transient must be read before it."""
        x = s.x1
        if x is None or s.end[0] != "event" or mp.inv is None:
            return x
        g, gx, _, gt = (np.array(v) for v in mp.inv(x, s.c, s.t1, s.ts))
        i = s.end[1]
        f = np.array(mp.f(x, s.c, s.t1, s.ts)[0]).ravel()
        gdot = float(gx[i] @ f + gt[i, 0])
        if gdot >= 0:
            return x
        tol = self.sim.event_tol * self.sim.modes.dae(s.combo).inv_nominal[i]
        back = (abs(float(np.ravel(g)[i])) + 10 * tol) / -gdot
        return x - f * back

    # ---- locating the times of features (extrema, crossings) from the recorded run --------
    def _feature_time(self, fi):
        if fi.kind == "at":
            return fi.t
        if fi.kind == "integral":
            return None
        if fi.kind == "event":
            names = [el.name for el in self.sim.modes.elements]
            if fi.signal not in names:
                raise GearlibError(f"{fi.name}: {fi.signal!r} is not a component with modes"
                                   + _hint(fi.signal, names))
            k = names.index(fi.signal)
            hits = [j for j, s in enumerate(self.segments) if s.end[0] in ("event", "breakpoint")
                    and s.next_combo is not None and s.combo[k] != s.next_combo[k]
                    and s.next_combo[k] == fi.level and fi.a <= s.t1 <= fi.b]
            if not hits:
                raise GearlibError(f"{fi.name}: {fi.signal} does not switch to mode {fi.level} in "
                                   f"[{fi.a:g}, {fi.b:g}] s")
            return ("segment", hits[0] if fi.which == "first" else hits[-1])
        y = self._sampled(fi.signal)
        t = self.res.time
        sel = (t >= fi.a) & (t <= fi.b)
        idx = np.nonzero(sel)[0]
        if not len(idx):
            raise GearlibError(f"{fi.name}: the window is outside the run")
        if fi.kind in ("max", "min"):
            k = idx[np.argmax(y[idx] if fi.kind == "max" else -y[idx])]
            tw = t[idx]  # between the samples beside the extreme one (events repeat a time)
            before, after = tw[tw < t[k]], tw[tw > t[k]]
            bracket = (before[-1] if len(before) else t[k], after[0] if len(after) else t[k])
            return self._refine(fi, t[k], extremum=True, bracket=bracket)
        lev = float(fi.level)
        d = y[idx] - lev
        ch = np.nonzero(((d[:-1] < 0) & (d[1:] >= 0)) | ((d[:-1] > 0) & (d[1:] <= 0)))[0]
        if not len(ch):
            raise GearlibError(f"{fi.name}: {fi.signal} does not cross {lev:g} in "
                               f"[{fi.a:g}, {fi.b:g}] s")
        j = idx[ch[0] if fi.which == "first" else ch[-1]]
        return self._refine(fi, 0.5 * (t[j] + t[j + 1]), extremum=False, bracket=(t[j], t[j + 1]))

    def _on_switch(self, t):
        """Whether ``t`` is the time of an event or breakpoint of the recorded run."""
        segs = self.tape.segments
        return any(b.t0 == t and a.end[0] in ("event", "breakpoint") for a, b in zip(segs, segs[1:]))

    def _sampled(self, name):
        """The signal ``name`` on the recorded samples (one evaluation per signal)."""
        y = self._samples.get(name)
        if y is None:
            m = self.sim.modes
            e = ca.SX(self.sig(name))
            # only the variables it depends on (all 293 of the Chariot's took 20x longer)
            used = [i for i, d in enumerate(ca.which_depends(e, m.var_syms, 1, False)) if d]
            f = ca.Function("y", [m.var_syms[used]], [e])
            V = np.vstack([self.res[m.var_names[i]] for i in used]) if used else \
                np.zeros((0, len(self.res.time)))
            y = np.array(f(V), dtype=float).ravel()
            if y.size == 1:  # a constant signal
                y = np.full(len(self.res.time), float(y[0]))
            self._samples[name] = y
        return y

    def _segment_at(self, t):
        """The recorded (unsplit) segment containing ``t``."""
        segs = self.tape.segments
        for s in segs:
            if s.t0 <= t < s.t1:
                return s
        return segs[-1]

    def _state_at(self, s, t):
        """State of the recorded trajectory at ``t`` inside segment ``s`` (re-integrated)."""
        mp = self.maps(s.combo)
        if t <= s.t0:
            return np.array(s.x0, float)
        return mp.flow(s, s.x0, np.zeros(mp.nq), s.t0, t - s.t0)[0][:mp.nx]

    def _refine(self, fi, t, extremum, bracket):
        """The root of ``dy/dt`` (extremum) or ``y - level`` (crossing) in ``bracket`` (the
        samples around it, clipped to the segment of ``t``): Newton with exact time derivatives
        of the signal, safeguarded by bisection. An extremum without a stationary point of its
        kind in the bracket sits at an end (a window's edge, an event): the better end is taken.

        The state at the bracket's start is integrated once from the segment's start, and each
        step integrates from there over at most two samples. (A re-integration from the
        segment's start for every step took other steps each time: its error, 1e-8 s in a
        crossing time at rtol 1e-8, kept the iteration from converging until its limit of 30.)
        Stops at 1e-13 relative, or where a step no longer halves the last (the noise floor)."""
        s = self._segment_at(t)
        mp = self.maps(s.combo)
        sig = mp.signal(fi.signal)
        lo, hi = max(bracket[0], s.t0, fi.a), min(bracket[1], s.t1, fi.b)
        xa = self._state_at(s, lo)

        def h(tt):  # (function whose root is sought, its time derivative, y)
            x = xa if tt == lo else mp.flow(s, xa, np.zeros(mp.nq), lo, tt - lo)[0][:mp.nx]
            y, _, _, _, yd, ydd = (float(np.array(v).ravel()[0]) for v in sig(x, s.c, tt, s.ts))
            return (yd, ydd, y) if extremum else (y - float(fi.level), yd, y)

        if not hi > lo:
            return lo
        ha, hb = h(lo), h(hi)
        if ha[0] == 0.0 or hb[0] == 0.0:
            return lo if ha[0] == 0.0 else hi
        # no root inside, or (extremum) only one of the other kind: the extremum is at an end
        if ha[0] * hb[0] > 0 or (extremum and (ha[0] > 0) != (fi.kind == "max")):
            if extremum:
                better = (ha[2] >= hb[2]) == (fi.kind == "max")
                return lo if better else hi
            return min(max(t, lo), hi)
        a, b = (lo, hi) if ha[0] < 0 else (hi, lo)  # h(a) < 0 < h(b)
        t = min(max(t, lo), hi)
        last = math.inf
        for _ in range(60):
            v, dv, _ = h(t)
            if v == 0.0:
                return t
            if v < 0:
                a = t
            else:
                b = t
            tn = t - v / dv if dv != 0 else math.nan
            if not min(a, b) < tn < max(a, b):  # Newton leaves the bracket: bisect
                tn = 0.5 * (a + b)
            d = abs(tn - t)
            if d <= 1e-13 * max(1.0, abs(t)) or abs(b - a) <= 1e-13 * max(1.0, abs(t)):
                return tn
            if d > 0.5 * last and d < 1e-9 * max(1.0, abs(t)):  # the noise floor
                return t
            t, last = tn, d
        return t

    # ---- sweeps -------------------------------------------------------------------------------
    def run(self, mode="forward", fallback=True, check_steps=True, verify=True):
        """Values and derivatives: ``{name: {"value": v, "d": {wrt: dv/dwrt}}}``; ``mode`` is
        "forward" (one tangent per parameter), "adjoint" (one reverse sweep per output) or
        "values" (no derivatives).

        Through more than ``ADJOINT_TRANSIENTS`` segments with fast unstable transients (long
        stick-slip chatter) the adjoint gains nothing over forward mode (see
        :meth:`_warn_adjoint`); there it warns and, with ``fallback``, computes the derivatives
        in forward mode instead.

        Where the adjoint cannot transpose a composite piece (see :meth:`_composite_seeds`:
        its columns cannot be integrated, they move in the step check, or the check itself
        cannot be integrated), it starts again with forward tangents from the start of the run
        through that piece's transient, to the event that ends it, and transposes only what
        follows (``self.forward_until``: the time up to which forward tangents were taken, else
        None).

        With ``verify`` (the default), the adjoint's derivatives are checked against one forward
        directional derivative (see :meth:`_verify_adjoint`); where they disagree it warns and,
        with ``fallback``, computes them in forward mode instead.

        ``self.mode_used`` says which mode computed the derivatives, ``self.composite_stats``
        how the adjoint's composite pieces were solved in its last sweep ("joint", "columns")
        and how many were given up ("forward"), ``self.step_checks`` how the step checks went
        (forward mode's, see :meth:`_step_check`, and the adjoint's of its composites, "moved"
        counting those given up), and ``self.adjoint_check`` the verification's numbers (None
        without one). ``check_steps=False`` leaves the step checks out: they cost a downshift
        sweep with 5 parameters at rtol 1e-10 28.5-30.0 s instead of 23.7-25.7 s; the
        adjoint's, within the noise."""
        if mode not in ("forward", "adjoint", "values"):
            raise GearlibError(f"mode must be 'forward', 'adjoint' or 'values', got {mode!r}")
        self._where = None
        if mode == "adjoint" and self._warn_adjoint(fallback):
            mode = "forward"
        self.mode_used = mode  # what computed the last run's derivatives
        self.composite_stats = {"joint": 0, "columns": 0, "forward": 0}
        self.step_checks = {"agreed": 0, "replaced": 0, "twinned": 0, "moved": 0,
                            "unchecked": 0}
        self.forward_until = self.adjoint_check = None
        try:
            if mode == "adjoint":
                values, D = self._adjoint_run(check_steps)
                if verify and not self._verify_adjoint(values, D, check_steps, fallback) \
                        and fallback:
                    self.mode_used = mode = "forward"
                    values, D = self._forward_run(check_steps)
            else:
                values, D = self._forward_run(check_steps, tangents=mode == "forward")
        except RuntimeError as exc:  # an IDAS failure inside CasADi
            raise self._integration_error(exc, mode) from None
        if mode == "values":
            return {fi.name: {"value": float(values[k]), "d": {}} for k, fi in enumerate(self.f)}
        return {fi.name: {"value": float(values[k]), "d": dict(zip(self.wrt, map(float, D[k])))}
                for k, fi in enumerate(self.f)}

    def _forward_run(self, check_steps, tangents=True, direction=None):
        """Values and forward derivatives (None without ``tangents``; one column along
        ``direction`` in the wrt parameters, if given)."""
        self._flow_idx = None
        _, values, D = self._forward_sweep(tangents=tangents, located=tangents,
                                           check_steps=check_steps, direction=direction)
        return values, D

    def _adjoint_run(self, check_steps):
        """Values and the adjoint's derivatives (see :meth:`run`)."""
        # the adjoint's primal: the integrators its backward solves differentiate (constant
        # states: the constants whose cotangents matter, the wrt parameters and held values)
        self._flow_idx = sorted(set(self.iw) | set(range(self.np, self.nc)))
        until = None  # the index of the segment that ends forward_until
        while True:
            nodes, values, D = self._forward_sweep(tangents=False, located=True,
                                                   check_steps=check_steps, forward_until=until)
            if self._failed is None:
                break
            # a composite piece that could not be transposed: forward tangents through its
            # whole transient (across breakpoints, to the event that ends it), the adjoint
            # after it
            segs = self.segments
            until = next((j for j in range(self._failed, len(segs))
                          if segs[j].end[0] == "event"), len(segs) - 1)
            self.forward_until = segs[until].t1
            self.composite_stats = {"joint": 0, "columns": 0,
                                    "forward": self.composite_stats["forward"] + 1}
            self.step_checks = dict.fromkeys(self.step_checks, 0) | {
                "moved": self.step_checks["moved"], "unchecked": self.step_checks["unchecked"]}
        if until is None or self._prefix is not None:
            D = np.vstack([self._reverse_sweep(nodes, k) for k in range(len(self.f))])
            if self._prefix is not None and self._prefix[4] is not None:
                D = self._twin_check(D, self._prefix[4])
        # (else the forward tangents reached every output: D is forward mode's)
        return values, D

    def _verify_adjoint(self, values, D, check_steps, fallback):
        """Check the adjoint's derivatives ``D`` against forward mode along one direction ``r``
        of the wrt parameters: a single forward tangent, ``dx/da`` for the parameters
        ``p + a r``, gives ``D r`` independently of the adjoint's composites and backward
        solves. The direction gives each parameter an equal share of the product: with the
        gradient in relative changes ``G_kj = D_kj p_j`` and each parameter's weight ``w_j =
        max_k |G_kj| / max_i |G_ki|`` (its share for the output it moves most), ``r_j = p_j u_j
        / max(w_j, 1e-3)``, ``u_j`` of fixed random sign and size in [0.5, 1.5]; so the
        relative error of a single derivative shows, down to 1e-3 of the largest.

        True where, for every output ``k``, ``|(D r)_k - (D_fwd r)_k| <= ADJOINT_CHECK_TOL *
        max(|terms|, |(D_fwd r)_k|, 10 rtol |y_k|)``, ``|terms|`` the Euclidean norm of the
        terms ``D_kj r_j`` (the floor: derivatives at the integration's noise). Else a warning
        naming the output and both numbers. ``self.adjoint_check`` keeps ``r``, both products,
        the largest error and the forward sweep's step checks. A forward sweep that fails is a
        warning that the adjoint is unchecked; one whose step check finds its tangent depending
        on the steps (see :meth:`_step_check`) leaves the adjoint unconfirmed.

        IDAS occasionally accepts an inaccurate integration of a Stribeck escape (see
        :meth:`_step_check`), and which step sequence meets one depends on the last bits of the
        arithmetic; the adjoint's composite pieces and backward solves are integrated with
        other steps than forward mode's. Through the downshift's chatter at rtol 1e-9, d
        speed(6 s)/d mu_s by the adjoint was 2.5e-3 and 3.8e-3 off forward mode with atol or
        rtol one ulp apart, every composite's check agreeing."""
        n = len(self.iw)
        if not n or not len(self.f):
            return True
        rng = np.random.default_rng(20)
        G = np.abs(D) * self._pbar
        w = np.max(G / np.maximum(np.max(G, axis=1, keepdims=True), np.finfo(float).tiny), axis=0)
        r = self._pbar / np.maximum(w, 1e-3) * rng.uniform(0.5, 1.5, n) * rng.choice([-1.0, 1.0], n)
        stats, checks = dict(self.composite_stats), dict(self.step_checks)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                _, Df = self._forward_run(check_steps, direction=r)
        except RuntimeError as exc:
            err = self._integration_error(exc, "forward")
            warnings.warn(f"the adjoint's derivatives could not be checked against forward mode "
                          f"({err}); they are unchecked", UserWarning, stacklevel=3)
            return True
        finally:  # the forward sweep's own step checks are kept in adjoint_check
            checked, self.composite_stats, self.step_checks = self.step_checks, stats, checks
        fwd, adj = Df[:, 0], D @ r
        scale = np.maximum(np.maximum(np.linalg.norm(D * r, axis=1), np.abs(fwd)),
                           10 * self.sim.rtol * np.abs(values))
        err = np.abs(adj - fwd) / np.maximum(scale, np.finfo(float).tiny)
        k = int(np.argmax(err))
        self.adjoint_check = {"direction": r, "adjoint": adj, "forward": fwd,
                              "error": float(err[k]), "step_checks": checked}
        steps = any("depend on the integrator's steps" in str(w.message) for w in caught)
        if err[k] <= ADJOINT_CHECK_TOL and not steps:
            return True
        what = ("computed in forward mode instead" if fallback else
                "returned as computed (fallback=False)")
        if steps:  # the forward tangent itself is ill-conditioned: forward mode says where
            warnings.warn(f"the adjoint's derivatives could not be checked: the forward tangent "
                          f"that checks them depends on the integrator's steps; {what}",
                          UserWarning, stacklevel=3)
            return False
        warnings.warn(
            f"the adjoint's derivatives of {self.f[k].name} disagree with forward mode along a "
            f"random direction in the parameters: {adj[k]:.8g} against "
            f"{fwd[k]:.8g}, {err[k]:.2g} of the gradient's size (tolerance "
            f"{ADJOINT_CHECK_TOL:g}); {what}", UserWarning, stacklevel=3)
        return False

    def _integration_error(self, exc, mode):
        """The SimulationError for an IDAS failure (``exc``) inside a sweep."""
        import re
        m = re.search(r'returned "([A-Z_]+)"', str(exc))
        reason = f"IDAS returned {m.group(1)}" if m else str(exc).strip().splitlines()[-1]
        s = self._where
        at = (f" in the segment [{s.t0:.9g}, {s.t1:.9g}] s, mode "
              f"{self.sim.modes.describe(s.combo)}" if s is not None else "")
        return SimulationError(
            f"the {mode} sensitivity integration failed{at}: {reason}. The sensitivities "
            f"can need more steps than the simulation (through stick-slip chatter "
            f"especially); try a looser rtol, or fewer than the {len(self.wrt)} parameters",
            time=None if s is None else s.t0,
            mode=None if s is None else self.sim.modes.describe(s.combo))

    def _warn_adjoint(self, fallback):
        """Warn when the adjoint passes through many fast unstable transients; True: use
        forward mode instead. There the adjoint gains nothing: each of its composite pieces
        carries a column per state and per constant (41 on the upshift with 20 parameters),
        so through the downshift's 28 slip phases it costs about as much as forward mode with
        20 tangents (17.4x a plain run against 17.6x at rtol 1e-7, measured on 2026-12-17),
        and at rtol 1e-7 it is further from the differences (d speed(8 s)/d mu_s with 20
        parameters: 0.15275, forward mode 0.15297, differences 0.15289; docs/optimisation.md,
        known limits)."""
        t_last = self._last_time()
        n = len({p.seg_t0 for p in self.segments if p.transient and p.seg_t0 < t_last})
        if n <= ADJOINT_TRANSIENTS:
            return False
        what = ("computed in forward mode instead (one tangent per parameter)" if fallback else
                "there the adjoint costs as much as forward mode and is less accurate at loose "
                "tolerances (mode='forward', or --mode forward)")
        warnings.warn(f"adjoint sensitivities through {n} segments with fast unstable transients "
                      f"(Stribeck breakaways and lock-ups) before t = {t_last:g} s: {what}",
                      UserWarning, stacklevel=3)
        return fallback

    def _probes(self, s):
        """(functional, sign, time) of the outputs read in segment ``s``."""
        out = []
        # the last segment read: a probe at its end time is read there (a later segment that
        # starts at that time, e.g. after an integral window edge, is not integrated)
        last = s is self.segments[-1] or s.t1 >= self._last_time()
        for k, fi in enumerate(self.f):
            if fi.kind == "integral":
                for sign, t in ((-1.0, fi.a), (1.0, fi.b)):
                    if (s.t0 < t <= s.t1) or (t == s.t0 == self.segments[0].t0):
                        out.append((k, sign, t))
            elif fi.kind != "event":
                t = self.times[k]
                if (s.t0 <= t < s.t1) or (last and t == s.t1):
                    out.append((k, 1.0, t))
        return out

    def _event_functionals(self, si):
        """Functionals that are the time of the event ending segment ``si``."""
        return [k for k, fi in enumerate(self.f) if fi.kind == "event" and self.times[k][1] == si]

    def _forward_sweep(self, tangents=True, located=None, check_steps=True, forward_until=None,
                       direction=None):
        """Primal quantities of every segment and, with ``tangents``, the forward derivatives.

        Tangents are fixed-time state sensitivities ``s = dx/dp`` and the derivatives ``dC`` of
        the constants. Across an event at ``t_e`` the standard jump applies,
        ``s+ = dPhi (s- + f- dte) + dPhi_c dC + dPhi_t dte - f+ dte``, with ``f-`` and ``f+`` the
        state derivatives of the two modes at the event, evaluated from the model (so a
        continuous transition cancels exactly, however large ``dte`` is).

        With ``located`` (the default with ``tangents``, and in the adjoint's sweep), a segment
        that ends at an event is integrated to where its guard is zero on the re-integrated
        trajectory itself (see :meth:`_to_event`), and the next segment starts from the
        transition there, at that time, not from the recorded state at the recorded event time:
        the two can be g / (dg/dt) apart, 8 us at the upshift's flat engagement (dg/dt =
        -1.5e-8 of the nominal per s), and tangents carried to the recorded point as if they
        belonged to it were 5.8e-6 off in d current(3.5 s)/d t_shift, forward and adjoint alike
        (3.1e-7 continued; 4e-8 against differences at rtol 1e-11), and 6.7 % off in d speed
        (8 s)/d mu_s through the downshift's chatter with 20 parameters at rtol 1e-10 (0.1 %
        continued). Only after a breakpoint (a fixed time) does a whole segment restart from
        its recorded start, and in "values" mode (``located`` False) every whole segment does.
        With ``check_steps``, forward tangents through fast unstable transients are checked
        (see :meth:`_step_check`).

        The adjoint's sweep (``self._flow_idx`` set) with ``forward_until``, a segment index:
        forward tangents through that segment and the transition after it, kept in
        ``self._prefix`` as ``(index, S, dC, D, twin)`` for :meth:`_reverse_sweep`, which ends
        on them (without a prefix, on ``self._start``: the tangents at the run's start). Where
        a composite piece cannot be transposed (see :meth:`_composite_flow`), the sweep stops
        there, ``self._failed`` its index (see :meth:`run`).

        With ``direction`` (a vector over the wrt parameters), one tangent column along it
        instead of one per parameter (the adjoint's check, :meth:`_verify_adjoint`)."""
        located = tangents if located is None else located
        adjoint = self._flow_idx is not None  # the adjoint's sweep
        wanted = tangents
        self._prefix = self._failed = None
        n = len(self.iw)
        nc, np_ = self.nc, self.np
        segs = self.segments
        first = segs[0]
        after_event = False
        mp = self.maps(first.combo)
        nq = mp.nq
        x, q, c = np.array(first.x0, float), np.zeros(nq), np.array(first.c, float)
        dC = np.zeros((nc, n))
        for j, i in enumerate(self.iw):
            dC[i, j] = 1.0
        S = np.zeros((mp.nx + nq, n))
        S[:mp.nx] = self.x0_jacobian if self.x0_jacobian is not None else self._start_jacobian(first)
        pbar = self._pbar
        if direction is not None:  # one tangent along the direction, held to the sum of the
            # tolerances of its parts (column j: atol / pbar_j)
            S, dC, n = S @ direction[:, None], dC @ direction[:, None], 1
            pbar = np.array([1.0 / np.sum(np.abs(direction) / pbar)])
        zero_t = np.zeros((3, n))
        values = np.zeros(len(self.f))
        D = np.zeros((len(self.f), n))
        # where the reverse sweep ends: before the first segment, on the start's tangents
        self._start = (-1, S.copy(), dC.copy(), D.copy(), None, None)
        nodes = []
        t_last = self._last_time()
        t_start = first.t0
        twin = None  # (columns before, time, mode) once the tangents are carried twice
        moved = None  # d (time of the event or breakpoint that starts the segment) / columns
        for si, s in enumerate(segs):
            if s.t0 > t_last:
                break  # no output depends on the rest of the run
            self._where = s
            prefix = adjoint and forward_until is not None and si <= forward_until
            tangents = wanted or prefix
            mp = self.maps(s.combo)
            node = _Node(s, mp)
            nodes.append(node)
            fine = getattr(s, "fine", False)
            if s.restart and not (located and after_event):  # from the recorded start
                # (the quadratures propagated)
                x, c, t_start = np.array(s.x0, float), np.array(s.rec_c, float), s.t0
                s.c = s.rec_c
            else:  # after an event, or a later piece of a segment: from the state propagated
                s.c = c  # (the piece's own flows and the adjoint read its constants from it)
            X0 = np.concatenate([x, q, [0.0]])
            P = np.concatenate([c, [t_start, s.t1 - t_start, s.ts]])
            seeds = (np.vstack([S, np.zeros((1, n))]), np.vstack([dC, zero_t])) if tangents else None
            # the adjoint through the first piece after an event into a fast unstable transient
            # (a Stribeck breakaway) and through the last piece of such a transient before its
            # event (a lock-up): the Jacobian of the transition before the piece and the piece
            # together, computed forward (see _composite_seeds); outputs read inside the piece
            # keep it an ordinary one. (After a breakpoint as well, it cost the upshift's
            # 20-parameter gradient 31x a plain run instead of 19x, for no gain; for the inner
            # pieces of a transient as well, the downshift's chatter at rtol 1e-7 with mu_s was
            # 5.7e-4 off forward mode instead of 7.5e-5.)
            comp = None
            if (adjoint and not prefix and si > 0 and s.transient and fine
                    and ((s.t0 == s.seg_t0 and nodes[-2].kind == "event") or s.end[0] == "event")
                    and nodes[-2].trans is not None and not self._probes(s)
                    and not (forward_until is not None and si - 1 <= forward_until)):
                comp = self._composite_seeds(nodes[-2], nq)
                r = self._composite_flow(mp, s, X0, P, comp, located,
                                         check_steps and nodes[-2].seg.into_transient)
                if r is None:
                    self._failed = si
                    return nodes, values, D
                xe, A, P = r
            if comp is None:
                if tangents:
                    xe, A = mp.tangent_flow(fine, X0, P, *seeds, pbar)
                    if (twin is None and check_steps and si > 0 and fine
                            and nodes[-2].seg.into_transient and s.end[0] != "event"):
                        xe, A, A2 = self._step_check(mp, X0, P, seeds, pbar, xe, A)
                        if A2 is not None:  # carry both on: n columns more from here
                            twin = (n, s.t0, self.sim.modes.describe(s.combo))
                            A = np.hstack([A, A2])
                            dC = np.hstack([dC, dC])
                            D = np.hstack([D, D])
                            pbar = np.concatenate([pbar, pbar])
                            n *= 2
                            zero_t = np.zeros((3, n))
                            S = np.hstack([S, S])
                            seeds = (np.vstack([S, np.zeros((1, n))]), np.vstack([dC, zero_t]))
                elif nq == 0 and s.x1 is not None and not located:
                    xe, A = np.concatenate([s.x1, [0.0]]), None
                else:
                    xe, A = mp.flow(s, x, q, t_start, s.t1 - t_start, self._flow_idx)[0], None
                if located and s.end[0] == "event":
                    xe, A, P = self._to_event(mp, s, X0, P, xe, A, seeds, pbar)
            t_end = t_start + P[nc + 1]
            out = {"xf": xe, "fine": fine}
            if comp is not None:
                node.comp = (A, comp[2])
                A = None
            node.X0, node.P, node.out, node.x_end = X0, P, out, xe
            A = A[:-1] if tangents else None
            for k, sign, t in self._probes(s):
                fi = self.f[k]
                if t == s.t1:  # at the end of the segment: the segment's own flow
                    xo, X0o, Po, outo, Ao = xe, X0, P, out, A
                elif t == s.t0:  # at its start: no flow at all
                    xo, X0o, Po, outo, Ao = np.concatenate([X0[:-1], [0.0]]), None, None, None, S
                else:
                    Po = np.concatenate([c, [t_start, t - t_start, s.ts]])
                    X0o, outo = X0.copy(), {"fine": fine}
                    if tangents:
                        xo, Ao = mp.tangent_flow(fine, X0, Po, *seeds, pbar)
                        Ao = Ao[:-1]
                    else:
                        xo = mp.flow(s, x, q, t_start, t - t_start, self._flow_idx)[0]
                    outo["xf"] = xo
                node.probes.append((k, sign, t, X0o, Po, outo, xo))
                values[k] += sign * self._output_value(fi, mp, s, xo, t)
                if tangents:
                    w, wc = self._output_row(fi, mp, s, xo, t)
                    D[k] += sign * (w @ Ao + wc @ dC)
                    if X0o is None and k in self.kinks and moved is not None:
                        # an extremum on a switch: y(t_s(p)), the switch's time moving too
                        D[k] += sign * self._rate(fi, mp, s, xo, t) * np.tile(moved, n // len(moved))
            x_end = xe[:mp.nx]
            fe, qe = (np.array(v).ravel() for v in mp.f(x_end, s.c, t_end, s.ts))
            f_minus = np.concatenate([fe, qe])
            if s.end[0] == "event":
                g, gx, gc, gt = (np.array(v) for v in mp.inv(x_end, s.c, t_end, s.ts))
                i = s.end[1]
                gdot = float(gx[i] @ fe + gt[i, 0])
                if gdot == 0.0:
                    raise SimulationError(f"the event at t = {s.t1:.9g} s is tangential (dg/dt = "
                                          f"0): its time is not differentiable", time=s.t1)
                node.kind, node.ginfo = "event", (np.concatenate([gx[i], np.zeros(nq)]), gc[i], gdot)
                g_end = float(np.ravel(g)[i])  # the guard's overshoot at the located point
            elif s.end[0] == "breakpoint":
                row = np.zeros(nc)
                row[:np_] = np.array(self.tev_jac(self.tape.pv))[self.tape.breakpoint_exprs[s.end[1]]]
                node.kind, node.ginfo = "breakpoint", row
            else:
                node.kind = s.end[0]
            for k in self._event_functionals(si):
                values[k] = s.t1
            if tangents:
                dte = self._dte(node, A, dC)
                for k in self._event_functionals(si):
                    D[k] = dte
                if node.kind in ("event", "breakpoint"):
                    for k, sign, t, X0o, _, _, xo in node.probes:
                        if k in self.kinks and X0o is X0:  # read at the end, on the switch
                            D[k] += sign * self._rate(self.f[k], mp, s, xo, t) * dte
            if s.next_combo is None or si == len(segs) - 1 or s.t1 >= t_last:
                break
            # transition into the next segment
            nmp = self.maps(s.next_combo)
            Vv, Vx, Vc, Vt = (np.array(v) for v in mp.V(x_end, s.c, t_end, s.next_ts))
            Vv, Vt = Vv.ravel(), Vt.ravel()
            sel = self.sim.modes.index_of_states(nmp.dae)
            c_new = np.array(s.c, float)
            if s.captured:
                hv = self.sim.modes.hold_values(Vv, self.tape.pv)
                for kk in s.captured:
                    sl = self.sim.modes.hold_slices[kk]
                    c_new[sl] = hv[sl.start - np_:sl.stop - np_]
            x_new = Vv[sel]
            fp, qp = (np.array(v).ravel() for v in nmp.f(x_new, c_new, t_end, s.next_ts))
            f_plus = np.concatenate([fp, qp])
            if tangents and s.into_transient:
                # into a fast unstable transient: f- and f+ at the crossing itself, g / (dg/dt)
                # before the located point (see _to_event; at a Stribeck breakaway the new
                # slip's initial acceleration is proportional to the guard's overshoot, and
                # -f+ dte put it into every tangent, which the escape amplified). Not in the
                # adjoint's sweep: with it there, the upshift's 20-parameter gradient went from
                # 4.0e-7 to 1.4e-6 of forward mode's (the cause is not known)
                past = g_end / node.ginfo[2]
                f_minus = f_minus - past * np.array(mp.fdot(x_end, s.c, t_end, s.ts)).ravel()
                f_plus = f_plus - past * np.array(nmp.fdot(x_new, c_new, t_end, s.next_ts)).ravel()
            node.trans = (Vx, Vc, Vt, f_minus, f_plus, Vv, sel)
            if tangents:
                S, dC = self._jump(node, A, dC, dte)
                moved = dte if node.kind in ("event", "breakpoint") else None
                if prefix and si == forward_until:
                    self._prefix = (si, S, dC, D.copy(), twin, moved)
            x, q, c, t_start = x_new, xe[mp.nx:mp.nx + nq], c_new, t_end
            after_event = s.end[0] == "event"
        if twin is not None and self._prefix is None:
            D = self._twin_check(D, twin)
        return nodes, values, D

    def _step_check(self, mp, X0, P, seeds, pbar, xe, A):
        """The first piece after an event into a fast unstable transient, checked against
        integrations with other steps (:meth:`_consensus`): ``(xe, A, A2)``, the piece's end
        state and tangents (the sweep's own, or those of two other integrations that agree with
        each other where the sweep's does not) and, where no two of them agree, a second tangent
        set ``A2`` to carry on (else None).

        IDAS occasionally accepts an inaccurate integration of such an escape: at the
        downshift's first breakaway (rtol 1e-9, atol 1e-9 * 1e-2, mu_s one ulp below its
        value, one tangent column along -0.094 mu_s), the sweep's own integration of the first
        piece ended 5e-5 rad/s and 8 % (tangents) away from integrations at 0.3, 0.1, 0.03, 3
        and 10 times the tolerances, which agreed with each other to 2e-3, and d speed(6 s)/d
        mu_s came out 0.6533 instead of 0.7016. Which step sequence meets such a step depends
        on the last bits of the arithmetic. Where no two integrations agree, the sweep carries
        both sets on (``_twin_check``): the end of the piece is no measure of the error in the
        outputs. Where the piece cannot be integrated with other steps, it is counted as
        unchecked (``step_checks``)."""
        verdict, alt = self._consensus(mp, X0, P, *seeds, pbar, A)
        self.step_checks[verdict] += 1
        if verdict == "replaced":
            return alt[0], alt[1], None
        return xe, A, (alt[1] if verdict == "twinned" else None)

    def _twin_check(self, D, twin):
        """The derivatives of the first tangent set (see ``_step_check``), with a warning where
        the second differs by more than ``TWIN_TOL`` (relative, with a floor of 1e-6 of the
        output's largest derivative). Either can be the better one (measured both ways), so
        the warning gives both."""
        n, t0, mode = twin
        D1, D2 = D[:, :n], D[:, n:]
        floor = 1e-6 * np.max(np.abs(D1), axis=1, keepdims=True)
        rel = np.abs(D1 - D2) / np.maximum(np.maximum(np.abs(D1), np.abs(D2)), floor + 1e-300)
        k, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
        if rel[k, j] > TWIN_TOL:
            warnings.warn(
                f"the forward derivatives through the fast unstable transient after the event at "
                f"t = {t0:.9g} s (mode {mode}) depend on the integrator's steps: d "
                f"{self.f[k].name}/d {self.wrt[j]} is {D1[k, j]:.6g}, and {D2[k, j]:.6g} with "
                f"that piece integrated with other steps ({rel[k, j]:.2g} apart). They are "
                f"ill-conditioned there at this tolerance; compare another rtol",
                UserWarning, stacklevel=4)
        return D1

    @staticmethod
    def _dte(node, A, dC):
        """Derivative of the time that ends ``node``'s segment w.r.t. the tangent columns
        (``A``: of its end state, ``dC``: of the constants)."""
        if node.kind == "event":
            gx, gc, gdot = node.ginfo
            return -(gx @ A + gc @ dC) / gdot
        if node.kind == "breakpoint":
            return node.ginfo @ dC
        return np.zeros(A.shape[1])

    def _jump(self, node, A, dC, dte):
        """Tangents ``(S, dC)`` at the start of the next segment from those at the end of
        ``node``'s, through its transition (see :meth:`_forward_sweep`)."""
        Vx, Vc, Vt, f_minus, f_plus, Vv, sel = node.trans
        nx = node.maps.nx
        dxe = A + np.outer(f_minus, dte)  # total derivative of the state at the event
        dV = Vx @ dxe[:nx] + Vc @ dC + np.outer(Vt, dte)
        dC = self._capture(node.seg, Vv, dV, dC)
        return np.vstack([dV[sel], dxe[nx:]]) - np.outer(f_plus, dte), dC

    def _composite_seeds(self, prev, nq):
        """Seeds ``(dX0, dP, dC1, scales)`` of a composite piece, the piece after the
        transition ending node ``prev``: the images under the jump condition (the identity
        where ``prev`` is an earlier piece of the same segment) of the unit tangents of prev's
        end state and of the adjoint's constants (one column each).

        A Stribeck breakaway starts at zero slip with zero slip acceleration (a grazing start)
        on the unstable slope of the friction law. The adjoint's backward solve of that piece
        carries a cotangent dominated by the slip-speed direction, which the growth amplifies
        without bound and the jump then multiplies by (nearly) zero; what is left of the other
        directions was 1.8 % off (upshift, d/d mu_s, rtol 1e-7). Forward from these seeds, the
        piece's Jacobian takes only the directions the jump produces, as forward tangents do,
        and the reverse sweep applies its transpose to the cotangent (and skips the
        transition's).

        The last piece of a slip phase before its lock-up gets the same: there the slip runs
        into zero on the same unstable slope, and the backward solve starts from the event
        time's cotangent along the slip. With it (2026-12-17), the downshift's chatter at
        rtol 1e-7 (d speed(6 s)/d mu_s) went from 1.6 % off forward mode to 7.5e-5, and the
        upshift's gradient at 8 s, after the high clutch's lock at 5.45 s, from 1.9e-7 of its
        largest scaled component to 1.5e-8.

        ``scales``: the column magnitudes for :meth:`_ModeMaps.tangent_flow`. A constant's
        column is scaled by its size, as parameter tangents are. A state's unit tangent moves
        the event by ``dte`` (441 s per rad of the bull gear's angle at the upshift's
        breakaway, through the shaft stiffness); its column carries ``f dte`` terms that cancel
        in the continuous states but leave the overshoot of the located event in the new slip,
        times ``dte``. Scaled by ``1 / max(|dte|, 1 s)``, the error test is not driven by that
        column: the upshift's 20-parameter gradient at rtol 1e-10 went from 1.4e-5 (columns
        scaled by the states' sizes; unscaled, that piece took 88000 steps) to 1.1e-6 of its
        largest component in scaled parameters ``p dy/dp`` (4.7e-5 by the backward solve), all
        with CasADi's QR as IDAS's linear solver; with CSparse's LU (the default now), 2.6e-7.
        Rebasing the columns so that all but one leave the event time alone did not help."""
        nc, idx = self.nc, self._flow_idx
        pmp = prev.maps
        nxq = pmp.nx + nq
        ncol = nxq + len(idx)
        A0 = np.zeros((nxq, ncol))
        A0[:, :nxq] = np.eye(nxq)
        dC0 = np.zeros((nc, ncol))
        dC0[idx, nxq + np.arange(len(idx))] = 1.0
        dte = self._dte(prev, A0, dC0)
        S1, dC1 = self._jump(prev, A0, dC0, dte)
        sc = np.concatenate([1.0 / np.maximum(np.abs(dte[:nxq]), 1.0),
                             _sizes(np.asarray(prev.seg.c, float)[idx])])
        return (np.vstack([S1, np.zeros((1, ncol))]), np.vstack([dC1, np.zeros((3, ncol))]), dC1, sc)

    def _composite_flow(self, mp, s, X0, P, comp, located, check=False):
        """End state, Jacobian columns and P of a composite piece (see :meth:`_composite_seeds`),
        or None where the adjoint cannot transpose it (then :meth:`run` takes forward tangents
        through its transient).

        All columns are integrated in one solve, with at most ``COMPOSITE_STEPS`` steps. Where
        that fails and the piece does not end at an event (whose location must be one for all
        columns), one solve per column: in the downshift's chatter each column alone took
        ~1000-1300 steps where the 20 together ran out of 200000. Where that fails too: None.

        With ``check`` (the first piece after a breakaway, where forward mode checks its steps
        too), None also where the columns move in :meth:`_composite_check`."""
        from .simulate import quiet_stderr
        dX0, dP, _, sc = comp
        kind = None
        with quiet_stderr():  # IDAS's own message of a failed try
            try:
                xe, A = mp.tangent_flow(True, X0, P, dX0, dP, sc, COMPOSITE_STEPS)
                if located and s.end[0] == "event":
                    xe, A, P = self._to_event(mp, s, X0, P, xe, A, (dX0, dP), sc, COMPOSITE_STEPS)
                kind = "joint"
            except RuntimeError:
                pass
            if kind is None and not (located and s.end[0] == "event"):
                try:
                    cols = [mp.tangent_flow(True, X0, P, dX0[:, [j]], dP[:, [j]], sc[[j]],
                                            COMPOSITE_STEPS) for j in range(dX0.shape[1])]
                    xe, A, kind = cols[0][0], np.hstack([a for _, a in cols]), "columns"
                except RuntimeError:
                    pass
            if kind is None or (check and not self._composite_check(mp, X0, P, dX0, dP, sc, A)):
                return None
        self.composite_stats[kind] += 1
        return xe, A, P

    def _composite_check(self, mp, X0, P, dX0, dP, sc, A):
        """False where a composite piece's columns ``A`` are not confirmed by integrations with
        other steps (:meth:`_consensus`), or where it cannot be integrated again (then the
        adjoint takes forward tangents through the transient, which check their own steps; see
        :meth:`run`).

        One column is integrated again, a fixed random combination of the seeds, each at its
        integrated scale ``sc``. All of them again had doubled the adjoint's time through the
        downshift's chatter (28 checks; rtol 1e-7, mu_s alone: 33 s instead of 16 s); one
        costs 0.99x-1.00x (that case, and the upshift's 20-parameter gradient at rtol 1e-10)."""
        rng = np.random.default_rng(0)
        r = rng.uniform(0.5, 1.5, len(sc)) * rng.choice([-1.0, 1.0], len(sc)) * sc
        verdict, _ = self._consensus(mp, X0, P, dX0 @ r[:, None], dP @ r[:, None], [1.0],
                                     A @ r[:, None], COMPOSITE_STEPS)
        self.step_checks["moved" if verdict in ("replaced", "twinned") else verdict] += 1
        return verdict == "agreed"

    @staticmethod
    def _consensus(mp, X0, P, dX0, dP, pbar, A, max_steps=None):
        """The tangents ``A`` of a fine piece against integrations of the same piece with other
        steps (at 0.1, 10 and 0.3 times the tolerances, as far as needed): ``(verdict, alt)``.
        "agreed": one of them agrees with ``A`` (every column within ``STEP_CHECK_TOL`` of its
        size); "replaced": two of them agree with each other and not with ``A``, ``alt`` the
        first of the two as ``(end state, tangents)``; "twinned": no two agree, ``alt`` the
        first other integration; "unchecked": none could be integrated (IDAS ran out of steps),
        ``alt`` None."""
        from .simulate import quiet_stderr

        def close(a, b):
            scale = np.maximum(np.linalg.norm(b, axis=0), np.finfo(float).tiny)
            return np.max(np.linalg.norm(a - b, axis=0) / scale) <= STEP_CHECK_TOL

        alts = []
        for factor in (0.1, 10.0, 0.3):
            try:
                with quiet_stderr():
                    alt = mp.tangent_flow(True, X0, P, dX0, dP, pbar, max_steps, tol_factor=factor)
            except RuntimeError:
                continue
            if close(A, alt[1]):
                return "agreed", alt
            if any(close(a[1], alt[1]) for a in alts):
                return "replaced", next(a for a in alts if close(a[1], alt[1]))
            alts.append(alt)
        return ("twinned", alts[0]) if alts else ("unchecked", None)

    def _to_event(self, mp, s, X0, P, xe, A, seeds, pbar, max_steps=None):
        """End a segment that ends at an event where the event's guard is zero on the
        trajectory just re-integrated, not at the recorded event time.

        The re-integration from the segment's start takes other steps than the recorded run.
        Through a Stribeck breakaway or lock-up (growth rates of 1e5-1e7 /s) the two
        trajectories part: the re-integrated one can still slip by a few Stribeck velocities at
        the recorded lock time. The tangents there belong to a different phase of the transient,
        and the event-time sensitivity from them was wrong by percents at every lock. Newton on
        ``g(x(t_e)) = 0`` along the same trajectory (extended or shortened by a short solve of
        state and tangents together, or, without tangents, re-integrated whole as the adjoint
        sweep does) makes the state, its tangents and the guard belong together.

        An event that starts a fast unstable transient is located to ``SWEEP_EVENT_TOL`` of
        the simulator's event tolerance, in practice to the guard's round-off: the overshoot of
        a guard within that tolerance starts a Stribeck escape early, and the tangents of the
        downshift's first breakaway (a slow start, then growth rates up to 1.8e7 /s) took it
        up, by up to 27 % of d speed/d mu_s at rtol 1e-10 (docs/optimisation.md, "Events
        located to round-off"). Other events keep the simulator's tolerance: located to
        round-off as well, the downshift's d speed(8 s)/d mu_s with 5 parameters went from
        0.1530 to 0.1501 (differences: 0.1529-0.1531)."""
        nc, nx = self.nc, mp.nx
        i = s.end[1]
        tol = self.sim.event_tol * self.sim.modes.dae(s.combo).inv_nominal[i]
        if s.into_transient:
            tol *= SWEEP_EVENT_TOL
        c, t0, H0 = P[:nc], float(P[nc]), float(P[nc + 1])

        def guard(x, H):  # g and dg/dt of the event's invariant (> 0 inside the mode)
            g, gx, _, gt = (np.array(v) for v in mp.inv(x[:nx], c, t0 + H, s.ts))
            f = np.array(mp.f(x[:nx], c, t0 + H, s.ts)[0]).ravel()
            return float(np.ravel(g)[i]), float(gx[i] @ f + gt[i, 0])

        whole = A is None  # no tangents: re-integrated whole, as the adjoint sweep does

        def advance(base, H):  # state (and tangents) at t0 + H, continuing from ``base``
            Hb, xb, Ab = base
            if whole:
                return mp.flow(s, X0[:nx], X0[nx:-1], t0, H, self._flow_idx)[0], None
            return mp.tangent_flow(False, np.concatenate([xb[:-1], [0.0]]),
                                   np.concatenate([c, [t0 + Hb, H - Hb, s.ts]]), Ab, seeds[1],
                                   pbar, max_steps)

        # safeguarded Newton in H: a point is (H, x, tangents, g, dg/dt); lo has g > 0, hi g < 0,
        # and each new point is continued from the nearer of the two
        pt = (H0, xe, A, *guard(xe, H0))
        g0 = pt[3]
        lo, hi = (pt, None) if g0 > 0 else (None, pt)
        for _ in range(60):
            H, xe, A, g, gd = pt
            if abs(g) <= tol:
                break
            if lo is not None and hi is not None:
                if hi[0] - lo[0] <= 4 * np.finfo(float).eps * max(1.0, abs(t0 + H)):
                    break
                near = min((lo, hi), key=lambda p: abs(p[3]))
                Hn = near[0] - near[3] / near[4] if near[4] < 0 else None
                if Hn is None or not lo[0] < Hn < hi[0]:
                    Hn = 0.5 * (lo[0] + hi[0])
            else:
                near = lo or hi
                if not near[4] < 0:  # moving away from the event: no root along this way
                    break
                Hn = near[0] - near[3] / near[4]
            if abs(Hn - H) <= 4 * np.finfo(float).eps * max(1.0, abs(t0 + H)):
                break  # the guard's round-off: the event time is resolved
            # the event may move into an earlier piece of the segment (H < 0: integrated
            # backward along the same mode), not before the segment
            if not t0 + Hn > s.seg_t0:
                raise SimulationError(
                    f"the re-integrated segment [{s.seg_t0:.9g}, {s.t1:.9g}] s, mode "
                    f"{self.sim.modes.describe(s.combo)}, meets its event before it starts (guard "
                    f"{g0:.3g} at the recorded event time): the re-integration does not follow "
                    f"the recorded switching; try a tighter rtol", time=t0,
                    mode=self.sim.modes.describe(s.combo))
            base = min((p for p in (lo, hi) if p is not None), key=lambda p: abs(p[0] - Hn))
            xn, An = advance(base[:3], Hn)
            pt = (Hn, xn, An, *guard(xn, Hn))
            if pt[3] > 0:
                lo = pt
            else:
                hi = pt
        H, xe, A = pt[:3]
        P = P.copy()
        P[nc + 1] = H
        return xe, A, P

    def _last_time(self):
        """The latest time any functional reads."""
        t = -math.inf
        for k, fi in enumerate(self.f):
            if fi.kind == "integral":
                t = max(t, fi.b)
            elif fi.kind == "event":
                t = max(t, self.segments[self.times[k][1]].t1)
            else:
                t = max(t, self.times[k])
        return t

    def _output_value(self, fi, mp, s, xo, t):
        if fi.kind == "integral":
            return xo[mp.nx + self.integrands.index(fi.signal)]
        if fi.kind == "crossing":
            return t
        return float(np.array(mp.signal(fi.signal)(xo[:mp.nx], s.c, t, s.ts)[0]).ravel()[0])

    @staticmethod
    def _rate(fi, mp, s, xo, t):
        """dy/dt of the functional's signal along the mode of ``s`` at state ``xo``, time ``t``."""
        return float(np.array(mp.signal(fi.signal)(xo[:mp.nx], s.c, t, s.ts)[4]).ravel()[0])

    def _output_row(self, fi, mp, s, xo, t):
        """d output = w . (state tangent at fixed t) + wc . dC."""
        nx, nq = mp.nx, mp.nq
        w = np.zeros(nx + nq)
        wc = np.zeros(self.nc)
        if fi.kind == "integral":
            w[nx + self.integrands.index(fi.signal)] = 1.0
            return w, wc
        y, yx, yc, yt, yd, _ = (np.array(v) for v in mp.signal(fi.signal)(xo[:nx], s.c, t, s.ts))
        scale = 1.0
        if fi.kind == "crossing":  # y(t_c) = level: dt_c = -dy / (dy/dt)
            scale = -1.0 / float(np.ravel(yd)[0])
        w[:nx] = scale * yx.ravel()
        wc[:] = scale * yc.ravel()
        return w, wc

    def _capture(self, s, Vv, dV, dC):
        """Tangent of the constants after a transition that captures held values."""
        if not s.captured:
            return dC
        Hv, Hp = (np.array(v) for v in self.hold_jac(Vv, self.tape.pv))
        dC = dC.copy()
        np_ = self.np
        base = dC[:np_].copy()
        for kk in s.captured:
            sl = self.sim.modes.hold_slices[kk]
            r = slice(sl.start - np_, sl.stop - np_)
            dC[sl] = Hv[r] @ dV + Hp[r] @ base
        return dC

    def _reverse_sweep(self, nodes, k):
        """Gradient of functional ``k``: the transpose of the forward sweep, segment by segment
        backwards, with one adjoint IDAS solve per segment (and per output read in it); a
        composite piece's forward Jacobian stands for its solve and the transition before it
        (see :meth:`_composite_seeds`)."""
        np_, nc = self.np, self.nc
        Sn = None  # cotangent of the next segment's start sensitivity
        Cn = np.zeros(nc)  # ... of its constants
        carry = None  # from a composite node: cotangents of this node's end state and constants
        # forward tangents up to segment ``stop`` (-1: the start's), where the sweep ends on them
        stop, Sp, dCp, Dp, _, moved = self._prefix or self._start
        kink_b = 0.0  # cotangent of the time of the switch that starts the node after this one
        for si in range(len(nodes) - 1, stop, -1):
            node = nodes[si]
            self._where = node.seg
            s, mp = node.seg, node.maps
            nx, nq = mp.nx, mp.nq
            Cb = np.zeros(nc)
            A_b = np.zeros(nx + nq)
            dte_b = (1.0 if k in self._event_functionals(si) else 0.0) + kink_b
            kink_b = 0.0
            if node.trans is not None and Sn is not None:
                Vx, Vc, Vt, f_minus, f_plus, Vv, sel = node.trans
                dte_b -= float(f_plus @ Sn)
                nn = len(sel)
                dV_b = np.zeros(Vx.shape[0])
                dV_b[sel] += Sn[:nn]
                dxe_b = np.zeros(nx + nq)
                dxe_b[nx:] += Sn[nn:]
                keep = np.ones(nc, dtype=bool)
                if s.captured:
                    Hv, Hp = (np.array(v) for v in self.hold_jac(Vv, self.tape.pv))
                    for kk in s.captured:
                        sl = self.sim.modes.hold_slices[kk]
                        r = slice(sl.start - np_, sl.stop - np_)
                        dV_b += Hv[r].T @ Cn[sl]
                        Cb[:np_] += Hp[r].T @ Cn[sl]
                        keep[sl] = False
                Cb[keep] += Cn[keep]
                dxe_b[:nx] += Vx.T @ dV_b
                Cb += Vc.T @ dV_b
                dte_b += float(Vt @ dV_b)
                A_b += dxe_b
                dte_b += float(f_minus @ dxe_b)
            if carry is not None:
                A_b = A_b + carry[0]
                Cb[self._flow_idx] += carry[1]
                carry = None
            if node.kind in ("event", "breakpoint") and k in self.kinks:
                # an extremum read at the end of this segment, on its switch, moves with it
                dte_b += sum(sign * self._rate(self.f[k], mp, s, xo, t)
                             for kk, sign, t, X0o, _, _, xo in node.probes
                             if kk == k and X0o is node.X0)
            if node.kind == "event":
                gx, gc, gdot = node.ginfo
                A_b -= gx * (dte_b / gdot)
                Cb -= gc * (dte_b / gdot)
            elif node.kind == "breakpoint":
                Cb += node.ginfo * dte_b
            Sb = np.zeros(nx + nq)
            pairs = []
            for (kk, sign, t, X0o, Po, outo, xo) in node.probes:
                if kk == k:
                    w, wc = self._output_row(self.f[k], mp, s, xo, t)
                    Cb += sign * wc
                    if X0o is None:
                        Sb += sign * w  # read at the segment start
                        if k in self.kinks:  # on a switch, whose time moves too
                            kink_b += sign * self._rate(self.f[k], mp, s, xo, t)
                    elif X0o is node.X0:
                        A_b = A_b + sign * w  # read at the segment end
                    else:
                        pairs.append((X0o, Po, outo, sign * w))
            if node.comp is not None:
                J, dC1 = node.comp
                g = np.concatenate([A_b, [0.0]]) @ J + Cb @ dC1
                nxq = nodes[si - 1].maps.nx + nq
                carry = (g[:nxq], g[nxq:])
                Sn, Cn = None, np.zeros(nc)
                continue
            pairs.insert(0, (node.X0, node.P, node.out, A_b))
            for X0_, P_, out_, seed in pairs:
                if not np.any(seed):
                    continue
                xb0, pb = mp.reverse(X0_, P_, out_, np.concatenate([seed, [0.0]]),
                                      self._flow_idx)
                Sb += xb0[:-1]
                Cb += pb[:nc]
            Sn, Cn = Sb, Cb
        # (Sn, Cn): cotangents of the tangents at the start of segment stop + 1
        return Dp[k] + Cn @ dCp + Sn @ Sp + (kink_b * moved if moved is not None else 0.0)

    def _start_jacobian(self, seg):
        """d x0 / d wrt from fixed start values (parameters such as ``w0``)."""
        flat, m = self.sim.flat, self.sim.modes
        dae = m.dae(seg.combo)
        out = np.zeros((dae.nx, len(self.iw)))
        for j, v in enumerate(dae.state_vars):
            for u in flat.variables:
                if dae.red.alias_of[u][0] is not v:
                    continue
                st = u.spec.start
                par = u.owner._params.get(st) if isinstance(st, str) and hasattr(u.owner, "_params") else None
                if par is not None and par.given and par.full_name in flat.param_index:
                    i = flat.param_index[par.full_name]
                    if i in self.iw:
                        a = float(ca.evalf(substitute(dae.red.alias_of[u][1], m.c, seg.c)))
                        out[j, self.iw.index(i)] = 1.0 / a
                    break
        return out


def sensitivity(sim, results, outputs, wrt, *, mode="forward", signals=None, x0_jacobian=None,
                fallback=True):
    """Exact derivatives of ``outputs`` (Functionals or spec strings, see :func:`parse`) of a
    run recorded with ``tape=True``, w.r.t. the free parameters ``wrt`` (see
    :meth:`Sensitivity.run` for ``mode`` and ``fallback``)."""
    outs = [o if isinstance(o, Functional) else parse(o) for o in outputs]
    return Sensitivity(sim, results, outs, wrt, signals, x0_jacobian).run(mode, fallback)


def plain_scenario_sensitivity(t_end):
    """A scenario ``sensitivity`` hook for runs that start from fixed start values."""
    def sens(sim, outputs, wrt, params, mode):
        res = sim.run(t_end, params=params, tape=True)
        return sensitivity(sim, res, outputs, wrt, mode=mode)
    return sens


def add_cli(sub):
    """``gearlib sensitivity SYSTEM --of OUTPUT ... --wrt NAME[,NAME] --json FILE``."""
    p = sub.add_parser(
        "sensitivity", help="exact derivatives of outputs w.r.t. parameters, through the events",
        description="Outputs: NAME@T (value at time T), int:NAME@A:B (integral), max:/min:NAME@A:B, "
                    "cross:/crosslast:NAME@A:B=LEVEL (time of the first/last crossing), "
                    "event:/eventlast:ELEMENT@A:B=MODE (time of the first/last switch of a clutch "
                    "or brake into MODE, e.g. event:clutch_high@3:8=0 for its lock).")
    p.add_argument("system")
    p.add_argument("--scenario", default=None)
    p.add_argument("--of", action="append", required=True, metavar="OUTPUT")
    p.add_argument("--wrt", action="append", required=True, metavar="NAME[,NAME...]")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--mode", choices=("forward", "adjoint"), default="forward",
                   help="forward: one tangent per parameter; adjoint: one reverse sweep per "
                        "output (through long stick-slip chatter it warns and uses forward mode)")
    p.add_argument("--rtol", type=float, default=1e-10,
                   help="integration tolerance (default 1e-10: derivatives through stick-slip "
                        "events are more sensitive to integration error than the solution)")
    p.add_argument("--json", default=None, metavar="FILE")
    p.set_defaults(func=_cmd_sensitivity)


def _cmd_sensitivity(args):
    import json
    import sys
    from .cli import parse_sets
    from .registry import get
    from .simulate import Simulator
    spec = get(args.system)
    sc = spec.scenario(args.scenario)
    if sc.sensitivity is None:
        raise GearlibError(f"system {spec.name!r} scenario {sc.name!r} has no sensitivity support")
    opts = dict(spec.simulator_options)
    opts.update(rtol=args.rtol, atol=args.rtol * 1e-2)
    sim = Simulator(spec.build(), **opts)
    sets = parse_sets(args.set, sim.flat)
    wrt = [w.strip() for item in args.wrt for w in item.split(",") if w.strip()]
    outputs = [parse(o) for o in args.of]
    result = sc.sensitivity(sim, outputs, wrt, sets, args.mode)
    doc = {"system": spec.name, "scenario": sc.name, "mode": args.mode, "rtol": args.rtol,
           "of": result}
    text = json.dumps(doc, indent=1)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
        print(f"wrote {args.json}")
    for name, r in result.items():
        print(f"{name} = {r['value']:.9g}")
        for w, d in r["d"].items():
            print(f"    d/d{w} = {d:.9g}")
    return 0


def _sizes(v):
    """|v|, with 1 where v is zero: the magnitudes that scale tangent columns."""
    a = np.abs(v)
    return np.where(a > 0, a, 1.0)


def _copy_segment(s, a, b, end, next_combo, next_ts, captured):
    from .simulate import Segment
    return Segment(s.combo, a, b, s.x0, s.z0, s.c, s.ts, end, next_combo, next_ts, tuple(captured))


def _hint(name, candidates):
    import difflib
    close = difflib.get_close_matches(name, list(candidates), n=3)
    return f"; did you mean {', '.join(close)}?" if close else ""

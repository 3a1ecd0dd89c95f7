"""The hybrid simulator: an event loop over per-mode IDAS integrators.

Each mode combination gets its own CasADi IDAS integrator (built on first use, then cached) over
a normalised time ``tau in [0, 1]``, ``t = t0 + H tau``, so one integrator serves segments of any
start and length. The invariants of the active mode are zero-crossing functions; when one is
about to fail, IDAS's root finding locates the instant and a transition freezes the solution there
(an extra state ``alive`` goes to 0 and the event time is stored), so one call returns the
trajectory up to the event. The loop then looks for the next consistent mode combination, maps the
state and restarts. Breakpoints of inputs (``time_events``) end segments exactly.

Why not CasADi's built-in event transitions for the whole run: per-mode DAEs have different
dimensions (a stuck clutch removes a state), which one fixed-structure integrator cannot express,
and the own loop keeps every segment a plain smooth IDAS problem, which is what the sensitivity
analysis differentiates (see :mod:`gearlib.sensitivity`).
"""
from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import time as _time
from collections import Counter, deque

import casadi as ca
import numpy as np

from .errors import EventBudgetError, ModelError, SimulationError, StructureError
from .flatten import FlatSystem
from .modes import ModeManager
from .results import Event, Results
from .symbolic import Var, segment_time, time as TIME


class Simulator:
    """Builds a model once and simulates it, possibly many times.

    Parameters
    ----------
    model : Model or FlatSystem
    rtol, atol : IDAS tolerances (``atol`` is scaled by each state's nominal value)
    dt : largest spacing of output samples [s]
    grid : output samples per integrator call (a call spans at most ``grid * dt``)
    event_tol : relative tolerance of invariants (scaled by their nominal values)
    max_events : event budget of one run
    energy : integrate supplied and dissipated energy (for the energy audit)
    solver_options : extra IDAS options (e.g. ``{"max_multistep_order": 2}``)
    jit : compile the DAE functions with gcc (CasADi JIT, ``compiler='shell'``)
    """

    def __init__(self, model, *, rtol=1e-8, atol=1e-10, dt=1e-3, grid=200, event_tol=1e-10,
                 max_events=20000, energy=False, solver_options=None, jit=False,
                 zeno_window=1e-9, zeno_count=200, max_steps=20000):
        self.flat = model if isinstance(model, FlatSystem) else FlatSystem(model)
        self.modes = ModeManager(self.flat)
        self.modes.base()  # structural errors of the mode-independent equations surface here
        self.rtol, self.atol, self.dt, self.grid = rtol, atol, dt, int(grid)
        self.event_tol = event_tol
        self.max_events = max_events
        self.energy = energy
        self.solver_options = dict(solver_options or {})
        self.jit = jit
        self.zeno_window, self.zeno_count = zeno_window, zeno_count
        self.max_steps = int(max_steps)
        self._integrators = {}
        self._outmaps = {}
        self._start_info = None
        self.stats = Counter()

    # ---- public -----------------------------------------------------------------------------
    def run(self, t_end, *, t_start=0.0, params=None, initial_mode=None, initial_state=None,
            dt=None) -> Results:
        """Simulate from ``t_start`` to ``t_end``.

        ``params``: {name: value} overrides of free parameters; ``initial_mode``: {component:
        code} to start from (checked for consistency); ``initial_state``: {variable: value}
        overriding start values (e.g. a steady state).
        """
        if not (math.isfinite(t_end) and t_end > t_start):
            raise ModelError(f"t_end = {t_end} must be finite and greater than t_start = {t_start}")
        run = _Run(self, t_start, t_end, params, initial_mode, initial_state, dt or self.dt)
        return run.execute()

    # ---- integrators ------------------------------------------------------------------------
    def integrator(self, dae):
        key = dae.combo
        F = self._integrators.get(key)
        if F is None:
            tic = _time.perf_counter()
            F = self._build_integrator(dae)
            self._integrators[key] = F
            self.stats["integrators_built"] += 1
            self.stats["build_s"] += _time.perf_counter() - tic
        return F

    def n_energy(self):
        return 2 if self.energy else 0

    def _build_integrator(self, dae):
        m = self.modes
        nx, nz, nc = dae.nx, dae.nz, m.c.numel()
        ne = self.n_energy()
        X = ca.SX.sym("X", nx + ne + 3)
        Z = ca.SX.sym("Z", nz)
        P = ca.SX.sym("P", nc + 3)
        tau = ca.SX.sym("tau")
        c, t0, H, ts = P[:nc], P[nc], P[nc + 1], P[nc + 2]
        t = t0 + H * tau
        x = X[:nx]
        alive = X[nx + ne]
        xdot, alg = dae.fn("ode")(x, Z, c, t, ts)
        rhs = [alive * H * xdot]
        if ne:
            e = dae.fn("energy")(x, Z, c, t, ts)
            rhs.append(alive * H * e[1:3])
        rhs.append(ca.SX.zeros(3))
        d = {"x": X, "p": P, "t": tau, "ode": ca.vertcat(*rhs)}
        if nz:
            d["z"] = Z
            d["alg"] = alg
        opts = {"reltol": self.rtol, "abstol": self.atol, "max_num_steps": self.max_steps,
                "calc_ic": True, "disable_internal_warnings": True}
        nominal = [float(v.spec.nominal) for v in dae.state_vars] + [1.0] * ne + [1.0, 1.0, 1.0]
        opts["abstolv"] = [self.atol * max(n, 1e-12) for n in nominal]
        ninv = dae.inv.numel()
        if ninv:
            g, _ = dae.fn("inv")(x, Z, c, t, ts)
            tol = 2.0 * self.event_tol * dae.inv_nominal
            d["zero"] = alive * (g + ca.DM(tol)) + (1 - alive)
            idx = ca.SX.sym("index")
            tt = ca.SX.sym("t")
            xin = ca.SX.sym("xin", X.numel())
            zin = ca.SX.sym("zin", nz)
            pin = ca.SX.sym("pin", P.numel())
            uin = ca.SX(0, 1)
            post = ca.vertcat(xin[:nx + ne], 0, tt, idx)
            tr = ca.Function("freeze", [idx, tt, xin, zin, pin, uin], [post, zin],
                             ca.event_in(), ca.event_out())
            opts.update(transition=tr, max_events=2, max_event_iter=50, event_tol=1e-15)
        if self.jit:
            opts.update(jit=True, compiler="shell", jit_options={"flags": ["-O2"], "verbose": False})
        opts.update(self.solver_options)
        grid = np.linspace(0.0, 1.0, self.grid + 1)[1:]
        with quiet_stderr():  # CasADi warns that event support is experimental
            F = ca.integrator(f"mode_{len(self._integrators)}", "idas", d, 0.0, list(grid), opts)
        return F

    def outputs_map(self, dae):
        f = self._outmaps.get(dae.combo)
        if f is None:
            f = dae.fn("outputs").map(self.grid)
            self._outmaps[dae.combo] = f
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
        self.times, self.rows, self.mode_rows = [], [], []
        self.events = []
        self.energy_rows = []
        self.n_events = 0
        self.recent = deque()
        self.switch_count = Counter()
        tol = sim.event_tol
        self.tol = tol

    # ---- breakpoints ------------------------------------------------------------------------
    def breakpoints(self):
        flat = self.flat
        if not flat.time_events:
            return []
        f = ca.Function("tev", [flat.p], [ca.vertcat(*[te for te, _ in flat.time_events])])
        vals = np.array(f(self.pv)).ravel()
        out = sorted({float(v) for v in vals if math.isfinite(v) and self.t0 < v < self.t1})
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
                elif name in bound:
                    if bvals is None:
                        bvals = np.array(ca.Function("b", [flat.p], [flat.bound_exprs])(self.pv)).ravel()
                    V[k] = bvals[bound[name]]
                    fixed[k] = True
            elif st is not None:
                V[k] = float(st)
        for name, value in self.initial_state.items():
            k = self._var_index(name)
            V[k] = float(value)
            fixed[k] = True
        return V, fixed

    def _var_index(self, name):
        try:
            return self.m.var_names.index(name)
        except ValueError:
            raise ModelError(f"initial_state: no variable {name!r} in the model") from None

    def initial_x(self, dae, V, fixed, c):
        """State of ``dae`` from start values; raises ModelError on conflicting fixed starts."""
        flat = self.flat
        red = dae.red
        roots = {}
        f = dae.fn("alias") if "alias" in dae._fns else None
        a_b = self._alias_numeric(dae, c)
        x = np.zeros(dae.nx)
        pos = {v.sym.element_hash(): k for k, v in enumerate(dae.state_vars)}
        chosen = {}
        for k, v in enumerate(flat.variables):
            root, _, _ = red.alias_of[v]
            if root is None:
                continue
            j = pos.get(root.sym.element_hash())
            if j is None:
                continue
            a, b = a_b[k]
            if fixed[k] and a != 0:
                val = (V[k] - b) / a
                if j in chosen:
                    prev_k, prev = chosen[j]
                    if abs(prev - val) > 1e-9 * (1 + abs(prev)):
                        return None, (flat.variables[prev_k].full_name, v.full_name)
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
    def evaluate(self, combo, t, ts, V, holds, x_given=None):
        """Check a candidate combination at a switching instant.

        Returns (failing element indices, x, z, c)."""
        dae = self.m.dae(combo)
        c = np.concatenate([self.pv, holds])
        x = dae.state_from_values(V) if x_given is None else x_given
        z = dae.consistent_z(x, c, t, ts, dae.z_guess_from_values(V))
        if not dae.inv.numel():
            return set(), x, z, c
        g, gd = dae.fn("inv")(x, z, c, t, ts)
        g = np.array(g).ravel()
        gd = np.array(gd).ravel()
        tol = self.tol * dae.inv_nominal
        bad = set()
        for i in range(len(g)):
            if not np.isfinite(g[i]):
                bad.add(dae.inv_owner[i])
            elif g[i] > tol[i]:
                continue
            elif g[i] >= -tol[i] and (gd[i] > tol[i] if dae.inv_strict[i] else gd[i] >= -tol[i]):
                continue  # on the boundary and moving inside
            else:
                bad.add(dae.inv_owner[i])
        return bad, x, z, c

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

    def resolve(self, t, ts, V, combo, holds, phase, budget=300):
        """Breadth-first search for a consistent mode combination near ``combo``."""
        elements = self.m.elements
        start = tuple(combo)
        frontier = deque([start])
        seen = {start}
        tried = 0
        structural = {}  # combination -> why it cannot be formed
        rejected = Counter()  # element -> how often its invariants failed
        while frontier:
            C = frontier.popleft()
            tried += 1
            if tried > budget:
                break
            h = self.holds_for(C, start if phase != "initial" else None, holds, V)
            try:
                bad, x, z, c = self.evaluate(C, t, ts, V, h)
            except StructureError as exc:
                structural[C] = str(exc)
                bad = {k for k in range(len(C)) if C[k] != start[k]} or set(range(len(C)))
            else:
                if not bad:
                    return C, x, z, c, h
                rejected.update(bad)
            for k in sorted(bad):
                mode = elements[k].modeset.modes[C[k]]
                if phase == "initial":
                    order = elements[k].modeset.start_order
                else:
                    order = list(mode.successors) + [c_ for c_ in elements[k].modeset.start_order
                                                     if c_ not in mode.successors]
                for code in order:
                    if code == C[k]:
                        continue
                    C2 = C[:k] + (code,) + C[k + 1:]
                    if C2 not in seen:
                        seen.add(C2)
                        frontier.append(C2)
        parts = []
        if rejected:
            parts.append("invariants fail for " + ", ".join(
                f"{elements[k].name} ({n}x)" for k, n in rejected.most_common()))
        for C, msg in list(structural.items())[:2]:
            parts.append(f"{self.m.describe(C)} cannot be formed: {msg}")
        raise SimulationError(
            f"no consistent mode at t = {t:.9g} s after trying {tried} combinations starting from "
            f"{self.m.describe(start)}; " + "; ".join(parts), time=t, mode=self.m.describe(start),
            state=self.state_dict(V), result=self.results(complete=False, message="no consistent mode"))

    def initial(self, t, ts):
        V, fixed = self.start_values()
        elements = self.m.elements
        combo = []
        for el in elements:
            code = self.initial_mode.get(el.name, el.modeset.start_order[0])
            if code not in el.modeset.modes:
                raise ModelError(f"initial_mode: {el.name} has no mode {code!r}; "
                                 f"modes are {list(el.modeset.modes)}")
            combo.append(code)
        combo = tuple(combo)
        # Start values define the physical state; the search only chooses modes. A combination
        # whose rigid constraints contradict fixed start values is inconsistent.
        budget, tried = 300, 0
        frontier = deque([combo])
        seen = {combo}
        conflict = None
        while frontier and tried < budget:
            C = frontier.popleft()
            tried += 1
            try:
                dae = self.m.dae(C)
            except StructureError as exc:
                if not elements:
                    raise
                conflict = exc
                bad = {k for k in range(len(C))}
                dae = None
            if dae is not None:
                h = self.m.hold_values(V, self.pv) if self.m.nh else np.zeros(0)
                c = np.concatenate([self.pv, h])
                x, clash = self.initial_x(dae, V, fixed, c)
                if clash is not None:
                    conflict = clash
                    bad = {k for k, code in enumerate(C) if elements[k].modeset.modes[code].equations
                           and any(True for _ in elements[k].holds)}
                    if not bad:
                        raise ModelError(f"fixed start values conflict: {clash[0]} and {clash[1]} are "
                                         f"rigidly related (gear or connection) but their start "
                                         f"values disagree; fix only one of them")
                else:
                    Vc = self.values(dae, x, c, t, ts, V)
                    bad, x, z, c = self.evaluate(C, t, ts, Vc, h, x_given=x)
                    if C == combo and self.initial_mode and bad:
                        names = ", ".join(elements[k].name for k in bad)
                        raise SimulationError(f"initial_mode is not consistent at t = {t:g} s for {names}",
                                              time=t, mode=self.m.describe(C))
                    if not bad:
                        return C, x, z, c, h
            for k in sorted(bad):
                for code in elements[k].modeset.start_order:
                    C2 = C[:k] + (code,) + C[k + 1:]
                    if C2 not in seen:
                        seen.add(C2)
                        frontier.append(C2)
        if isinstance(conflict, tuple):
            raise ModelError(f"fixed start values conflict in every consistent mode: {conflict[0]} "
                             f"and {conflict[1]}")
        if isinstance(conflict, StructureError):
            raise conflict
        raise SimulationError(f"no consistent initial mode at t = {t:g} s"
                              + (f": {conflict}" if conflict else ""), time=t)

    def values(self, dae, x, c, t, ts, V_guess=None):
        z = dae.consistent_z(x, c, t, ts, dae.z_guess_from_values(V_guess) if V_guess is not None
                             else np.zeros(dae.nz))
        return np.array(dae.fn("outputs")(x, z, c, t, ts)).ravel()

    def state_dict(self, V):
        return {n: float(v) for n, v in zip(self.m.var_names, V)}

    # ---- recording --------------------------------------------------------------------------
    def record(self, t, V, combo, E=None):
        self.times.append(np.atleast_1d(t))
        self.rows.append(np.atleast_2d(V))
        n = self.rows[-1].shape[0]
        self.mode_rows.append(np.tile(np.array(combo, dtype=int), (n, 1)) if combo else np.zeros((n, 0), int))
        if self.sim.energy:
            self.energy_rows.append(np.atleast_2d(E))

    def results(self, complete=True, message=""):
        flat = self.flat
        if self.times:
            T = np.concatenate(self.times)
            Vals = np.vstack(self.rows)
            M = np.vstack(self.mode_rows)
        else:
            T = np.zeros(0)
            Vals = np.zeros((0, len(flat.variables)))
            M = np.zeros((0, len(self.m.elements)), int)
        names = list(self.m.var_names)
        units = {v.full_name: v.spec.unit for v in flat.variables}
        desc = {v.full_name: v.spec.description for v in flat.variables}
        res = Results(T, Vals, names, units, M, [el.name for el in self.m.elements], self.events,
                      desc, parameters={n: float(v) for (n, _, _, _), v in zip(flat.free, self.pv)},
                      stats=dict(self.sim.stats), complete=complete, message=message)
        if self.sim.energy and self.energy_rows:
            E = np.vstack(self.energy_rows)
            res.add_signal("energy.stored", E[:, 0], "J", "stored energy (kinetic, potential, magnetic)")
            res.add_signal("energy.supplied", E[:, 1], "J", "energy supplied by sources since start")
            res.add_signal("energy.dissipated", E[:, 2], "J", "energy dissipated since start")
        return res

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
        V = self.values(dae, x, c, t, ts)
        self.record(t, V, combo, self._energy_row(dae, x, z, c, t, ts, E_int))
        ne = sim.n_energy()
        h_limit, failures = math.inf, 0
        while t < self.t1 - 1e-15 * max(1.0, abs(self.t1)):
            seg_end = pieces[piece + 1]
            H = min(seg_end - t, sim.grid * self.dt, h_limit)
            if seg_end - (t + H) < 1e-12 * max(1.0, abs(seg_end)):
                H = seg_end - t
            F = sim.integrator(dae)
            X0 = np.concatenate([x, E_int[:ne], [1.0, 0.0, -1.0]])
            P = np.concatenate([c, [t, H, ts]])
            try:
                with quiet_stderr() as captured:
                    out = F(x0=X0, z0=z if dae.nz else ca.DM(0, 1), p=P)
            except RuntimeError as exc:
                exc.sundials = captured.text()
                # shorten the span to get as close to the failure as possible, then report
                failures += 1
                if failures > 40 or H < 1e-7 * max(1.0, abs(t)):
                    raise SimulationError(
                        f"integration failed in mode {m.describe(combo)} at t = {t:.9g} s (the "
                        f"last good state; no progress beyond t + {H:.3g} s): "
                        f"{_sundials_message(exc)}{exc.sundials}", time=t, mode=m.describe(combo),
                        state=self.state_dict(V),
                        result=self.results(False, "integration failed")) from None
                h_limit = 0.5 * H
                continue
            if h_limit < math.inf:
                h_limit *= 2.0
            sim.stats["integrator_calls"] += 1
            Xf = np.array(out["xf"])
            Zf = np.array(out["zf"]) if dae.nz else np.zeros((0, sim.grid))
            alive = Xf[dae.nx + ne, -1]
            taus = np.linspace(0.0, 1.0, sim.grid + 1)[1:]
            if alive < 0.5:
                tau_e = float(Xf[dae.nx + ne + 1, -1])
                idx = int(round(Xf[dae.nx + ne + 2, -1]))
                keep = taus < tau_e
            else:
                tau_e, idx = None, -1
                keep = np.ones(sim.grid, dtype=bool)
            nk = int(keep.sum())
            if not np.all(np.isfinite(Xf[:, :max(nk, 1)])):
                raise SimulationError(f"non-finite state in mode {m.describe(combo)} after t = {t:.9g} s",
                                      time=t, mode=m.describe(combo), state=self.state_dict(V),
                                      result=self.results(False, "non-finite state"))
            if nk:
                Vs = np.array(sim.outputs_map(dae)(Xf[:dae.nx, :], Zf, c, t + H * taus, ts))
                Tk = t + H * taus[:nk]
                Ek = None
                if sim.energy:
                    Ek = self._energy_cols(dae, Xf, Zf, c, t + H * taus, ts, ne)[:, :nk].T
                self.record(Tk, Vs[:, :nk].T, combo, Ek)
            if tau_e is None:
                t_new = t + H
                x = Xf[:dae.nx, -1]
                z = Zf[:, -1] if dae.nz else z
                E_int = Xf[dae.nx:dae.nx + ne, -1] if ne else E_int
                V = Vs[:, -1] if nk else V
                t = t_new
                if seg_end < self.t1 and abs(t - seg_end) <= 1e-12 * max(1.0, abs(seg_end)):
                    t = seg_end
                    piece += 1
                    ts = 0.5 * (pieces[piece] + pieces[piece + 1])
                    combo, x, z, c, h, V = self.switch(t, ts, dae, combo, x, z, c, h, V, E_int,
                                                       phase="breakpoint")
                    dae = m.dae(combo)
                continue
            # an invariant is about to fail: the state is frozen at the event
            t_e = t + H * tau_e
            x_e = Xf[:dae.nx, -1]
            E_int = Xf[dae.nx:dae.nx + ne, -1] if ne else E_int
            z_e = dae.consistent_z(x_e, c, t_e, ts, Zf[:, -1] if dae.nz else np.zeros(0))
            V_e = np.array(dae.fn("outputs")(x_e, z_e, c, t_e, ts)).ravel()
            self.record(t_e, V_e, combo, self._energy_row(dae, x_e, z_e, c, t_e, ts, E_int))
            t = t_e
            combo, x, z, c, h, V = self.switch(t, ts, dae, combo, x_e, z_e, c, h, V_e, E_int,
                                               phase="event", trigger=idx)
            dae = m.dae(combo)
        return self.results()

    def switch(self, t, ts, dae, combo, x, z, c, h, V, E_int, phase, trigger=None):
        """Re-resolve the mode at a breakpoint or an event; record the post-switch sample."""
        m = self.m
        # values at the switching instant with the (possibly new) segment time
        Vnow = np.array(dae.fn("outputs")(x, z, c, t, ts)).ravel()
        bad, _, _, _ = self.evaluate(combo, t, ts, Vnow, h, x_given=x)
        if not bad and phase == "breakpoint":
            if not np.array_equal(Vnow, V):
                self.record(t, Vnow, combo, self._energy_row(dae, x, z, c, t, ts, E_int))
            return combo, x, z, c, h, Vnow
        new, x2, z2, c2, h2 = self.resolve(t, ts, Vnow, combo, h, phase)
        dae2 = m.dae(new)
        V2 = np.array(dae2.fn("outputs")(x2, z2, c2, t, ts)).ravel()
        self.record(t, V2, new, self._energy_row(dae2, x2, z2, c2, t, ts, E_int))
        self.current = new
        for k, (a, b) in enumerate(zip(combo, new)):
            if a != b:
                self.events.append(Event(t, m.elements[k].name, int(a), int(b)))
                self.check_budget(t, k)
        return new, x2, z2, c2, h2, V2

    def check_budget(self, t, k):
        """Count a mode switch of element ``k``; stop chatter and Zeno behaviour with a clear error."""
        self.n_events += 1
        self.switch_count[k] += 1
        self.recent.append(t)
        while self.recent and t - self.recent[0] > self.sim.zeno_window:
            self.recent.popleft()
        name = self.m.elements[k].name
        if len(self.recent) > self.sim.zeno_count:
            raise EventBudgetError(
                f"Zeno behaviour: {len(self.recent)} mode switches within {self.sim.zeno_window:g} s "
                f"before t = {t:.9g} s, the last of {name}; the switches accumulate. Check the "
                f"friction and normal-force parameters of {name}.",
                time=t, mode=self.m.describe(self.current), result=self.results(False, "Zeno"))
        if self.n_events > self.sim.max_events:
            top, _ = self.switch_count.most_common(1)[0]
            top_name = self.m.elements[top].name
            times = [e.time for e in self.events if e.component == top_name][-50:]
            raise EventBudgetError(
                f"event budget of {self.sim.max_events} mode switches exhausted at t = {t:.9g} s: "
                f"{top_name} chatters ({self.switch_count[top]} switches, the last {len(times)} "
                f"between {times[0]:.6g} and {times[-1]:.6g} s). Raise max_events or check the "
                f"friction and normal-force parameters of {top_name}.", time=t,
                mode=self.m.describe(self.current), result=self.results(False, "event budget exhausted"))

    def _energy_row(self, dae, x, z, c, t, ts, E_int):
        if not self.sim.energy:
            return None
        e = np.array(dae.fn("energy")(x, z, c, t, ts)).ravel()
        return np.array([e[0], E_int[0], E_int[1]])

    def _energy_cols(self, dae, Xf, Zf, c, tt, ts, ne):
        f = dae._fns.get("energy_map")
        if f is None:
            f = dae.fn("energy").map(self.sim.grid)
            dae._fns["energy_map"] = f
        e = np.array(f(Xf[:dae.nx, :], Zf, c, tt, ts))
        return np.vstack([e[0], Xf[dae.nx:dae.nx + ne, :]])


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
        _SINK = tempfile.TemporaryFile()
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


def _sundials_message(exc):
    lines = [ln for ln in str(exc).splitlines() if ln.strip()]
    return lines[-1] if lines else repr(exc)


def simulate(model, t_end, *, t_start=0.0, params=None, initial_mode=None, initial_state=None,
             **options) -> Results:
    """Simulate ``model`` from ``t_start`` to ``t_end``; see :class:`Simulator` for options."""
    sim = model if isinstance(model, Simulator) else Simulator(model, **options)
    return sim.run(t_end, t_start=t_start, params=params, initial_mode=initial_mode,
                   initial_state=initial_state)

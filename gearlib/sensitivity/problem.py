"""The problem the sweeps solve: a recorded run cut into pieces, the functionals read from it,
the free parameters they are differentiated by, and what the chain rule needs besides the
modes' own functions (the Jacobians of held values and time events, the outputs' rows).

Built once per analysis; the sweeps only read it.
"""
from __future__ import annotations

import math
import warnings

import casadi as ca
import numpy as np

from ..errors import GearlibError, did_you_mean as hint
from ..expressions import evaluate, is_expression
from ..start import StartValues
from . import features
from .maps import ModeMaps
from .pieces import split


class IntegrationFailure(RuntimeError):
    """An IDAS failure inside a sweep, with the piece it happened in (None: before any)."""

    def __init__(self, cause, piece):
        super().__init__(str(cause))
        self.piece = piece


class Problem:
    """Functionals ``functionals`` of the run ``results`` (recorded with ``tape=True``) of
    ``sim``, to be differentiated by the free parameters ``wrt``.

    ``signals``: callable ``name -> SX expression of model variable symbols`` for derived
    signals (None for plain variable names); ``x0_jacobian``: optional ``(nx, n_wrt)``
    derivative of the first segment's start state (else the start depends on the parameters
    through fixed start values only, :meth:`start_jacobian`)."""

    def __init__(self, sim, results, functionals, wrt, signals=None, x0_jacobian=None):
        if getattr(results, "tape", None) is None:
            raise GearlibError("sensitivities need a run recorded with sim.run(..., tape=True)")
        self.sim, self.res, self.tape = sim, results, results.tape
        self.f = list(functionals)
        _check_span(self.f, float(results.time[0]), float(results.time[-1]))
        flat = sim.flat
        self.wrt = list(wrt)
        for w in self.wrt:
            if w not in flat.param_index:
                raise GearlibError(f"--wrt {w!r}: not a free parameter of the model" +
                                   hint(w, flat.param_index))
        unused = set(flat.unused_free_parameters()) & set(self.wrt)
        if unused:
            warnings.warn(f"{', '.join(sorted(unused))}: no equation, event or start value of the "
                          f"model uses it, so every derivative with respect to it is 0",
                          UserWarning, stacklevel=3)
        self.iw = [flat.param_index[w] for w in self.wrt]
        self.pbar = sizes(np.asarray(self.tape.pv, float).ravel()[self.iw])  # tangent scales
        self.sig = _signal_table(flat, signals)
        self._signals_key = id(signals) if signals is not None else None
        self.integrands = sorted({fi.signal for fi in self.f if fi.kind == "integral"})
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
        per = flat.periodic_events
        fp = ca.vertcat(*[a for a, _, _ in per]) if per else ca.SX(0, 1)
        pp = ca.vertcat(*[b for _, b, _ in per]) if per else ca.SX(0, 1)
        self.periodic_jac = ca.Function("pj", [flat.p], [ca.densify(ca.jacobian(fp, flat.p)),
                                                         ca.densify(ca.jacobian(pp, flat.p))])
        cuts = sorted({t for fi in self.f if fi.kind == "integral" for t in (fi.a, fi.b)})
        self.pieces = split(self.tape.segments, cuts, self.maps, sim)
        self._samples = {}  # signals on the recorded samples (features.sampled)
        self.times = [features.feature_time(self, fi) for fi in self.f]
        # extrema that sit on an event or a breakpoint (a kink): their time moves with it
        self.kinks = {k for k, fi in enumerate(self.f)
                      if fi.kind in ("max", "min") and features.on_switch(self, self.times[k])}
        self.t_last = self._last_time()
        #: the adjoint's constant states: the constants whose cotangents matter (the wrt
        #: parameters and the held values)
        self.adjoint_constants = sorted(set(self.iw) | set(range(self.np, self.nc)))

    def maps(self, combo) -> ModeMaps:
        """The :class:`ModeMaps` of a mode (cached on the simulator per mode, integrands and
        signal table)."""
        cache = self.sim.__dict__.setdefault("_sens_maps", {})
        key = (combo, tuple(self.integrands), self._signals_key)
        mp = cache.get(key)
        if mp is None:
            mp = ModeMaps(self.sim, self.sim.modes.dae(combo), self.sig, self.integrands)
            cache[key] = mp
        mp.signals = self.sig
        return mp

    # ---- where the functionals are read ----------------------------------------------------
    def probes(self, s):
        """(functional, sign, time) of the outputs read in piece ``s``."""
        out = []
        # the last piece read: a probe at its end time is read there (a later piece that
        # starts at that time, e.g. after an integral window edge, is not integrated)
        last = s is self.pieces[-1] or s.t1 >= self.t_last
        for k, fi in enumerate(self.f):
            if fi.kind == "integral":
                for sign, t in ((-1.0, fi.a), (1.0, fi.b)):
                    if (s.t0 < t <= s.t1) or (t == s.t0 == self.pieces[0].t0):
                        out.append((k, sign, t))
            elif fi.kind != "event":
                t = self.times[k]
                if (s.t0 <= t < s.t1) or (last and t == s.t1):
                    out.append((k, 1.0, t))
        return out

    def event_functionals(self, si):
        """Functionals that are the time of the event ending piece ``si``."""
        return [k for k, fi in enumerate(self.f) if fi.kind == "event" and self.times[k][1] == si]

    def _last_time(self):
        """The latest time any functional reads."""
        t = -math.inf
        for k, fi in enumerate(self.f):
            if fi.kind == "integral":
                t = max(t, fi.b)
            elif fi.kind == "event":
                t = max(t, self.pieces[self.times[k][1]].t1)
            else:
                t = max(t, self.times[k])
        return t

    # ---- the outputs and their rows ----------------------------------------------------------
    def output_value(self, fi, mp, c, ts, xo, t):
        if fi.kind == "integral":
            return xo[mp.nx + self.integrands.index(fi.signal)]
        if fi.kind == "crossing":
            return t
        return float(np.array(mp.signal(fi.signal)(xo[:mp.nx], c, t, ts)[0]).ravel()[0])

    @staticmethod
    def rate(fi, mp, c, ts, xo, t):
        """dy/dt of the functional's signal along the mode at state ``xo``, time ``t``."""
        return float(np.array(mp.signal(fi.signal)(xo[:mp.nx], c, t, ts)[4]).ravel()[0])

    def output_row(self, fi, mp, c, ts, xo, t):
        """d output = w . (state tangent at fixed t) + wc . dC."""
        nx, nq = mp.nx, mp.nq
        w = np.zeros(nx + nq)
        wc = np.zeros(self.nc)
        if fi.kind == "integral":
            w[nx + self.integrands.index(fi.signal)] = 1.0
            return w, wc
        y, yx, yc, yt, yd, _ = (np.array(v) for v in mp.signal(fi.signal)(xo[:nx], c, t, ts))
        scale = 1.0
        if fi.kind == "crossing":  # y(t_c) = level: dt_c = -dy / (dy/dt)
            scale = -1.0 / float(np.ravel(yd)[0])
        w[:nx] = scale * yx.ravel()
        wc[:] = scale * yc.ravel()
        return w, wc

    # ---- the transitions' and the start's parameter dependence -------------------------------
    def capture(self, s, Vv, dV, dC):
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

    def breakpoint_row(self, s):
        """d (time of the breakpoint that ends piece ``s``) / d constants."""
        row = np.zeros(self.nc)
        which = self.tape.breakpoint_exprs[s.end[1]]
        if isinstance(which, tuple):  # the n-th event first + n period of periodic series j
            j, n = which
            d_first, d_period = (np.array(o) for o in self.periodic_jac(self.tape.pv))
            row[:self.np] = d_first[j] + n * d_period[j]
        else:
            row[:self.np] = np.array(self.tev_jac(self.tape.pv))[which]
        return row

    def start_jacobian(self, seg):
        """d x0 / d wrt of the first segment's start state, through the fixed start values and
        the rigid relations that carry them to the states (:meth:`StartValues.x0_jacobian`)."""
        tape, sim = self.tape, self.sim
        start = StartValues(sim.flat, sim.modes, tape.pv, tape.given, dict(tape.initial_state))
        return start.x0_jacobian(sim.modes.dae(seg.combo), seg.c, self.iw)


def _check_span(functionals, t0, t1):
    """Every time and finite window end of ``functionals`` inside the run ``[t0, t1]`` (a
    value after the end is not 0: it is unknown)."""
    near = 1e-12 * max(1.0, abs(t0), abs(t1))
    for fi in functionals:
        # a window's infinite end is no bound (an event anywhere in the run)
        times = [fi.t] if fi.kind == "at" else [t for t in (fi.a, fi.b)
                                                 if t is not None and math.isfinite(t)]
        out = [t for t in times if t is not None and not (t0 - near <= t <= t1 + near)]
        if out:
            raise GearlibError(f"{fi.name}: the time {out[0]:g} s is outside the run ({t0:g} to "
                               f"{t1:g} s); ask for a time within it, or simulate longer")
        if fi.kind != "at" and fi.a is not None and fi.b is not None and not fi.a < fi.b:
            raise GearlibError(f"{fi.name}: the window [{fi.a:g}, {fi.b:g}] s is empty; give "
                               f"its start before its end")


def _signal_table(flat, signals):
    """``name -> SX`` of a signal: the ``signals`` table's, else a model variable's."""
    names = {v.full_name: v.sym for v in flat.variables}

    def sig(name):
        if signals is not None:
            e = signals(name)
            if e is not None:
                return ca.SX(e)
        if name in names:
            return names[name]
        if is_expression(name):
            return ca.SX(evaluate(name, sig, on="casadi"))
        raise GearlibError(f"unknown signal {name!r} (a model variable, a signal of the "
                           f"scenario or an expression of them)" + hint(name, names))
    return sig


def sizes(v):
    """|v|, with 1 where v is zero: the magnitudes that scale tangent columns."""
    a = np.abs(v)
    return np.where(a > 0, a, 1.0)

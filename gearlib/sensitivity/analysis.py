"""The analysis a user runs: :class:`Sensitivity` chooses the sweeps (forward, adjoint with its
check against forward mode, or values only) over a :class:`Problem` and reports their results.
"""
from __future__ import annotations

import re
import warnings

import numpy as np

from ..errors import GearlibError, SimulationError
from . import reverse
from .checks import twin_check
from .functionals import Functional, parse
from .problem import IntegrationFailure, Problem
from .sweep import ForwardSweep

#: more segments with fast unstable transients than this before the last output: the adjoint
#: warns (and, with the fallback, forward mode computes the derivatives)
ADJOINT_TRANSIENTS = 8
#: the adjoint's derivatives agree with a forward directional derivative to this fraction of
#: the gradient's size in relative parameter changes, or they are a warning (and, with the
#: fallback, forward mode's; Sensitivity._verify_adjoint)
ADJOINT_CHECK_TOL = 1e-3


class Sensitivity(Problem):
    """Forward and adjoint derivatives of functionals of one recorded run (the arguments are
    :class:`Problem`'s).

    After :meth:`run`: ``mode_used`` says which mode computed the derivatives,
    ``composite_stats`` how the adjoint's composite pieces were solved in its last sweep
    ("joint", "columns") and how many were given up ("forward"), ``step_checks`` how the step
    checks went (forward mode's, and the adjoint's of its composites, "moved" counting those
    given up), ``forward_until`` the time up to which the adjoint took forward tangents (else
    None) and ``adjoint_check`` the verification's numbers (None without one)."""

    mode_used = None
    composite_stats = step_checks = forward_until = adjoint_check = None

    def run(self, mode="forward", fallback=True, check_steps=True, verify=True):
        """Values and derivatives: ``{name: {"value": v, "d": {wrt: dv/dwrt}}}``; ``mode`` is
        "forward" (one tangent per parameter), "adjoint" (one reverse sweep per output) or
        "values" (no derivatives).

        Through more than ``ADJOINT_TRANSIENTS`` segments with fast unstable transients (long
        stick-slip chatter) the adjoint costs as much as forward mode: it warns and, with
        ``fallback``, computes the derivatives in forward mode. Where it cannot transpose a
        composite piece (its columns cannot be integrated, or they move in the step check), it
        starts again with forward tangents from the start of the run through that piece's
        transient, to the event that ends it, and transposes only what follows. With
        ``verify``, its derivatives are checked against one forward directional derivative
        (:meth:`_verify_adjoint`); where they disagree it warns and, with ``fallback``,
        computes them in forward mode. ``check_steps=False`` leaves out the step checks."""
        if mode not in ("forward", "adjoint", "values"):
            raise GearlibError(f"mode must be 'forward', 'adjoint' or 'values', got {mode!r}")
        if mode == "adjoint" and self._warn_adjoint(fallback):
            mode = "forward"
        self.mode_used = mode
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
        return {fi.name: {"value": float(values[k]), "d": dict(zip(self.wrt, map(float, D[k]), strict=True))}
                for k, fi in enumerate(self.f)}

    def _sweep(self, **kw):
        return ForwardSweep(self, check_steps=kw.pop("check_steps"),
                            counts=(self.composite_stats, self.step_checks), **kw).run()

    def _forward_run(self, check_steps, tangents=True, direction=None):
        """Values and forward derivatives (one column along ``direction`` in the wrt
        parameters, if given)."""
        r = self._sweep(tangents=tangents, located=tangents, check_steps=check_steps,
                        direction=direction)
        return r.values, r.D

    def _adjoint_run(self, check_steps):
        """Values and the adjoint's derivatives (see :meth:`run`)."""
        idx = self.adjoint_constants
        until = None  # the index of the piece that ends the forward prefix
        while True:
            r = self._sweep(tangents=False, located=True, check_steps=check_steps,
                            flow_idx=idx, forward_until=until)
            if r.failed is None:
                break
            # a composite piece that could not be transposed: forward tangents through its
            # whole transient (across breakpoints, to the event that ends it), the adjoint
            # after it
            segs = self.pieces
            until = next((j for j in range(r.failed, len(segs))
                          if segs[j].end[0] == "event"), len(segs) - 1)
            self.forward_until = segs[until].t1
            self.composite_stats.update(joint=0, columns=0,
                                        forward=self.composite_stats["forward"] + 1)
            for key in ("agreed", "replaced", "twinned"):
                self.step_checks[key] = 0
        if until is not None and r.prefix is None:
            return r.values, r.D  # the forward tangents reached every output
        D = np.vstack([reverse.gradient(self, r, k, idx) for k in range(len(self.f))])
        if r.prefix is not None and r.prefix[4] is not None:
            D = twin_check(D, r.prefix[4], self.f, self.wrt, stacklevel=4)
        return r.values, D

    def _verify_adjoint(self, values, D, check_steps, fallback):
        """Check the adjoint's derivatives ``D`` against forward mode along one direction ``r``
        of the wrt parameters (:meth:`_check_direction`): a single forward tangent gives
        ``D r`` independently of the adjoint's composites and backward solves.

        True where, for every output ``k``, ``|(D r)_k - (D_fwd r)_k| <= ADJOINT_CHECK_TOL *
        max(|terms|, |(D_fwd r)_k|, 10 rtol |y_k|)``, ``|terms|`` the Euclidean norm of the
        terms ``D_kj r_j`` (the floor: derivatives at the integration's noise). Else a warning
        naming the output and both numbers. ``self.adjoint_check`` keeps ``r``, both products,
        the largest error and the forward sweep's step checks. A forward sweep that fails is a
        warning that the adjoint is unchecked; one whose step check finds its tangent depending
        on the steps leaves the adjoint unconfirmed."""
        if not len(self.iw) or not len(self.f):
            return True
        r = self._check_direction(D)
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
            checked = self.step_checks
            self.composite_stats, self.step_checks = stats, checks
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

    def _check_direction(self, D):
        """The direction of the adjoint's check: each parameter gets an equal share of the
        product. With the gradient in relative changes ``G_kj = D_kj p_j`` and each
        parameter's weight ``w_j = max_k |G_kj| / max_i |G_ki|`` (its share for the output it
        moves most), ``r_j = p_j u_j / max(w_j, 1e-3)``, ``u_j`` of fixed random sign and size
        in [0.5, 1.5]; so the relative error of a single derivative shows, down to 1e-3 of the
        largest."""
        n = len(self.iw)
        rng = np.random.default_rng(20)
        G = np.abs(D) * self.pbar
        w = np.max(G / np.maximum(np.max(G, axis=1, keepdims=True), np.finfo(float).tiny), axis=0)
        return self.pbar / np.maximum(w, 1e-3) * rng.uniform(0.5, 1.5, n) * rng.choice([-1.0, 1.0], n)

    def _integration_error(self, exc, mode):
        """The SimulationError for an IDAS failure (``exc``) inside a sweep."""
        m = re.search(r'returned "([A-Z_]+)"', str(exc))
        reason = f"IDAS returned {m.group(1)}" if m else str(exc).strip().splitlines()[-1]
        s = exc.piece if isinstance(exc, IntegrationFailure) else None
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
        carries a column per state and per constant, so through long chatter it costs about as
        much as forward mode, and it is less accurate at loose tolerances
        (docs/optimisation.md, known limits)."""
        n = len({p.seg_t0 for p in self.pieces if p.transient and p.seg_t0 < self.t_last})
        if n <= ADJOINT_TRANSIENTS:
            return False
        what = ("computed in forward mode instead (one tangent per parameter)" if fallback else
                "there the adjoint costs as much as forward mode and is less accurate at loose "
                "tolerances (mode='forward', or --mode forward)")
        warnings.warn(f"adjoint sensitivities through {n} segments with fast unstable transients "
                      f"(Stribeck breakaways and lock-ups) before t = {self.t_last:g} s: {what}",
                      UserWarning, stacklevel=3)
        return fallback


def sensitivity(sim, results, outputs, wrt, *, mode="forward", signals=None, x0_jacobian=None,
                fallback=True):
    """Exact derivatives of ``outputs`` (Functionals or spec strings, see :func:`parse`) of a
    run recorded with ``tape=True``, w.r.t. the free parameters ``wrt`` (see
    :meth:`Sensitivity.run` for ``mode`` and ``fallback``)."""
    outs = [o if isinstance(o, Functional) else parse(o) for o in outputs]
    return Sensitivity(sim, results, outs, wrt, signals, x0_jacobian).run(mode, fallback)


def plain_scenario_sensitivity(t_end):
    """A scenario ``sensitivity`` hook for runs that start from fixed start values and end at
    ``t_end`` (unless the call gives another end)."""
    default_end = t_end

    def sens(sim, outputs, wrt, params, mode, t_end=None):
        res = sim.run(t_end or default_end, params=params, tape=True)
        return sensitivity(sim, res, outputs, wrt, mode=mode)
    return sens

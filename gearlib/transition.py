"""The choice of a mode combination at the start and at each switching instant.

A candidate combination is consistent when every element's invariants hold there: clearly
inside, or on the boundary and moving inside (a strict invariant, a sliding element's slip sign,
must move inside at a rate above its tolerance; within the round-off of a rate that is zero, the
second derivative decides, as MSL's startForward/startBackward follow the torque that breaks an
element away). An element that becomes rigid must have its held quantity at rest: a clutch
cannot lock while it slips. The search over combinations is :func:`gearlib.modesearch.search`.
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from . import modesearch
from .errors import ModelError, ParameterError, SimulationError, StructureError

#: an element may become rigid when its held quantity moves at most this many event tolerances
#: (times its slip-speed nominal): events are located within a few tolerances of the zero
LOCK_SLIP = 50.0
#: the round-off of an invariant's rate is estimated from states moved by this many ulps
ROUNDOFF_ULPS = 8.0
#: a slip within this many noise bands (Guards.noise_band) of zero is at zero for the choice of
#: a mode (a crossing is detected beyond guards.DETECT bands)
ACCEPT = 10.0


class NoConsistentMode(Exception):
    """No combination near the current one is consistent at time ``t``."""

    def __init__(self, message, t, mode):
        super().__init__(message)
        self.t, self.mode = t, mode


class ModeChoice:
    """Consistency checks and the search for a combination, for the modes ``m`` (a
    :class:`gearlib.modes.ModeManager`) with parameter values ``pv``, relative event tolerance
    ``tol`` and the noise bands of ``guards`` (:class:`gearlib.guards.Guards`)."""

    def __init__(self, m, pv, tol, guards):
        self.m, self.pv, self.tol, self.guards = m, pv, tol, guards
        self._why = {}  # combination -> its failing invariants at the last check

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
            for k, (a, b) in enumerate(zip(old, combo, strict=True)):
                if b in self.m.holding[k] and a not in self.m.holding[k]:
                    sl = self.m.hold_slices[k]
                    r = rates[sl.start - self.m.np:sl.stop - self.m.np]
                    rest = LOCK_SLIP * self.tol * self.m.rate_nominal[k] + ACCEPT * slip_band[k]
                    if not np.all(np.abs(r) <= rest):
                        moving.add(k)
        if not dae.inv.numel():
            self._why[combo] = [(k, "it slips, so it cannot lock") for k in moving]
            return moving, x, z, c
        g, gd = self.guards.sim.call(dae, "inv", x, z, c, t, ts)
        g = np.array(g).ravel()
        gd = np.array(gd).ravel()
        tol = self.tol * dae.inv_nominal
        band = ACCEPT * self.guards.noise_band(dae, x, z, c, t, ts)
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
        gdd, J = self.guards.sim.call(dae, "inv_marginal", x, z, c, t, ts)
        gdd = gdd.ravel()
        noise = np.abs(J) @ np.abs(np.concatenate([x, z])) * ROUNDOFF_ULPS * np.finfo(float).eps
        tol = self.tol * dae.inv_nominal
        return [i for i in idx if not (gd[i] >= -(noise[i] + tol[i]) and gdd[i] > 0)]

    def holds_for(self, combo, old_combo, old_holds, V):
        """Held values: kept for elements whose mode is unchanged, captured for the others."""
        if not self.m.nh:
            return np.zeros(0)
        new = self.m.hold_values(V, self.pv)
        h = np.array(old_holds, dtype=float) if old_holds is not None else new.copy()
        for k, (a, b) in enumerate(zip(combo, old_combo or combo, strict=True)):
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
        raise NoConsistentMode(
            f"no consistent mode at t = {t:.9g} s after trying {tried} combinations starting from "
            f"{self.m.describe(start)}; " + "; ".join(parts), t, self.m.describe(start))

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

    def initial(self, t, ts, start, initial_mode):
        """The consistent mode at the start ``t`` and its ``(combo, x, z, c, h)``, from the start
        values ``start`` (:class:`gearlib.start.StartValues`) and ``initial_mode``."""
        V, fixed = start.values()
        # held values (a stuck element's slip angle) from the start values carried through the
        # connections and gears, so that a fixed start angle is not lost by a stuck start
        V_held = (self.m.propagate_start(V, fixed, np.concatenate([self.pv, np.zeros(self.m.nh)]))
                  if self.m.nh else V)
        elements = self.m.elements
        combo = self.m.combo(initial_mode)
        # Start values define the physical state; the search only chooses modes. A combination
        # whose rigid constraints contradict fixed start values is inconsistent.
        conflict = None
        self._why = {}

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
            x, clash = start.initial_x(dae, V, fixed, c)
            if clash is not None:
                why, by_mode = clash
                conflict = why
                bad = {k for k, code in enumerate(C) if elements[k].modeset.modes[code].equations
                       and any(True for _ in elements[k].holds)} if by_mode else set()
                if not bad:
                    raise ModelError(why)
                if C == combo and initial_mode:
                    raise ModelError(f"initial_mode {self.m.describe(C)} is not consistent with "
                                     f"the start values at t = {t:g} s: {why}")
                return bad, None
            Vc = self.values(dae, x, c, t, ts, V)
            bad, x, z, c = self.evaluate(C, t, ts, Vc, h, x_given=x)
            if C == combo and initial_mode and bad:
                names = ", ".join(elements[k].name for k in bad)
                raise ModelError(f"initial_mode {self.m.describe(C)} is not consistent at t = "
                                 f"{t:g} s for {names}: {self.why_rejected(C, n=1)}. Change the "
                                 f"parameters or start values that make it fail (a stuck clutch "
                                 f"or brake needs a torque capacity above the torque it carries), "
                                 f"or start {names} in another mode")
            return bad, (x, z, c, h)

        C, found, _ = modesearch.search(combo, check, lambda C, k: elements[k].modeset.start_order)
        if C is not None:
            return (C, *found)
        if isinstance(conflict, str):
            fitted = [C for C, fails in self._why.items() if fails]
            where = (f"; in the modes that fit the start values the invariants fail: "
                     f"{self.why_rejected(fitted[0])}" if fitted else "")
            raise ModelError(f"fixed start values conflict in every consistent mode: {conflict}"
                             f"{where}")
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
        return self.guards.sim.call(dae, "outputs", x, z, c, t, ts)[0].ravel()

    def survives(self, dae, combo, found, c, ts, h):
        """Whether the mode ``combo`` is still consistent at a located crossing ``found``: a
        strict guard (a slip's sign) that left its noise band but moves back inside."""
        t_e, Xe, z_e, i = found
        if not dae.inv_strict[i]:
            return False
        x_e = Xe[:dae.nx]
        V = self.guards.sim.call(dae, "outputs", x_e, z_e, c, t_e, ts)[0].ravel()
        bad, _, _, _ = self.evaluate(combo, t_e, ts, V, h, x_given=x_e)
        return not bad

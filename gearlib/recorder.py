"""What a simulation run keeps of its solution: the output grid, the events and the ends.

The event loop samples every integrator call densely (at least one sample per internal step of
IDAS, so that no guard crossing passes unseen); the recorder keeps of those samples the first on
or after each point of the output grid ``t0 + k dt``, and every sample that the loop marks as
kept: the start, both sides of each event and breakpoint, the end. So the output's size follows
``(t1 - t0) / dt`` plus the events, not the number of integrator calls. ``dense=True`` keeps
every sample.

Samples are stored as raw solution blocks ``(combo, T, X, Z, c, ts)`` (mode, times, states with
the energy integrals, algebraic unknowns, constants, segment time); the outputs are evaluated
from them at the end of the run.
"""
from __future__ import annotations

import math

import numpy as np

#: a sample this fraction of ``dt`` before a grid point counts as on it (round-off of t + H tau)
_ON_GRID = 1e-6
#: a time this fraction of ``dt`` off a grid point, or a span this close to a whole number of
#: ``dt``, counts as on it (aligned_span)
_ALIGNED = 1e-6


class Recorder:
    """Solution samples of one run on the output grid ``t0 + k dt`` (``dense``: all of them)."""

    def __init__(self, t0: float, dt: float, dense: bool = False, grid: int = 1):
        self.t0, self.dt, self.dense = float(t0), float(dt), bool(dense)
        self.divisors = [d for d in range(1, grid + 1) if grid % d == 0]
        self.blocks = []
        self._next = 0  # index of the next grid point that has no sample yet
        self._tail = None       # the newest sample offered and not kept

    def add(self, combo, T, X, Z, c, ts, keep=False):
        """Offer samples at times ``T`` (states ``X``, unknowns ``Z`` as columns); ``keep``
        keeps all of them, otherwise only those that reach the next grid point."""
        T = np.atleast_1d(np.asarray(T, dtype=float))
        X = np.asarray(X, dtype=float).reshape(-1, len(T))
        Z = np.asarray(Z, dtype=float).reshape(-1, len(T))
        c = np.asarray(c, dtype=float)
        if keep or self.dense:
            sel = np.arange(len(T))
        else:
            sel = self._on_grid(T)
        if len(sel):
            self.blocks.append((tuple(combo), T[sel], X[:, sel], Z[:, sel], c, float(ts)))
            self._advance(T[sel[-1]])
        kept_last = len(sel) and sel[-1] == len(T) - 1
        self._tail = None if kept_last else (tuple(combo), T[-1:], X[:, -1:], Z[:, -1:], c, float(ts))

    def aligned_span(self, t, H):
        """``H`` shortened so that a call's ``grid`` samples fall on every grid point ``t0 + k
        dt`` it passes: from a grid point, a span of ``n dt`` with ``n`` a divisor of the
        samples per call (or ``dt / m``); from between grid points, a span that ends on the next
        one."""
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

    def keep_last(self):
        """Keep the newest sample offered (before an input jump, at the end of the run)."""
        if self._tail is not None:
            self.blocks.append(self._tail)
            self._advance(self._tail[1][-1])
            self._tail = None

    def last(self):
        """The newest sample offered, kept or not: ``(combo, t, x, z, c, ts)`` or None."""
        b = self._tail or (self.blocks[-1] if self.blocks else None)
        if b is None:
            return None
        combo, T, X, Z, c, ts = b
        return combo, T[-1], X[:, -1], Z[:, -1], c, ts

    def _on_grid(self, T):
        """Indices of the first sample on or after each grid point not yet covered."""
        k = self._grid_index(T)
        prev = np.concatenate([[self._next - 1], k[:-1]])
        return np.nonzero((k > prev) & (k >= self._next))[0]

    def _advance(self, t):
        self._next = max(self._next, int(self._grid_index(np.array([t]))[0]) + 1)

    def _grid_index(self, T):
        """Index of the last grid point on or before each time (a sample within round-off
        before a grid point is on it)."""
        return np.floor((T - self.t0) / self.dt + _ON_GRID).astype(np.int64)

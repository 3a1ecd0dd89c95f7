"""A mode's invariants as event functions: their values on samples, their noise bands, the first
crossing among a call's samples, and the bracketed location of the crossing.

An invariant ``g >= 0`` of the current mode is watched as ``h = g + 2 tol`` (positive inside),
``tol`` the event tolerance times the invariant's nominal size. A strict invariant (a sliding
element's slip sign) may stray below zero by integration error alone: its noise band (first
order in IDAS's error tolerances) keeps such dither from counting as a crossing. Between two
samples a crossing and return is caught by the cubic Hermite interpolant of ``h`` (values and
time derivatives at the samples).
"""
from __future__ import annotations

import math

import numpy as np

#: a slip's sign is a crossing when it falls below this many noise bands (the band is a
#: first-order estimate of the integration error; measured excursions of a slip that breaks
#: away with no acceleration reach 2 bands)
DETECT = 3.0


class LocateFailure(Exception):
    """The bracket ``[ta, tb]`` did not close on a crossing within the iteration budget."""

    def __init__(self, ta, tb):
        super().__init__(f"between t = {ta:.12g} and {tb:.12g} s")
        self.ta, self.tb = ta, tb


class Guards:
    """Evaluation of the current mode's invariants for the event loop of ``sim`` (a
    :class:`gearlib.simulate.Simulator`) at relative event tolerance ``tol``."""

    def __init__(self, sim, tol):
        self.sim = sim
        self.tol = tol

    def values(self, dae, X, Z, c, T, ts):
        """Invariants shifted by their tolerance (``h = g + 2 tol``, positive inside) and their
        time derivatives at the columns of ``X``."""
        n = X.shape[1]
        g, gd = self.sim.fast(dae, "inv", n)(X[:dae.nx, :], Z, c, T, ts)
        shift = (2.0 * self.tol * dae.inv_nominal)[:, None]
        return g + shift, gd.copy()

    def at(self, dae, t, X, z, c, ts):
        """``h`` and its rate at one point."""
        h, hd = self.values(dae, np.asarray(X).reshape(-1, 1), np.asarray(z).reshape(-1, 1), c,
                            np.array([t]), ts)
        return h[:, 0], hd[:, 0]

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
        (``None`` if none), and the values ``h`` at ``t`` and the samples. A failure is a fall
        below zero by more than the noise band, or a dip there between two samples; it begins in
        the interval after the last point at which the failing guards were still at or above
        zero. A guard that dithers about zero within the integration error of the values it is
        made of (a clutch that breaks away with a relative acceleration near zero) and comes
        back has no resolvable crossing."""
        if not dae.inv.numel():
            return None, None
        G, Gd = self.values(dae, Xf, Zf, c, T, ts)
        g0, gd0 = self.values(dae, x.reshape(-1, 1), z.reshape(-1, 1), c, np.array([t]), ts)
        G = np.hstack([g0, G])
        Gd = np.hstack([gd0, Gd])
        tt = np.concatenate([[t], T])
        band = DETECT * self.noise_band(dae, x, z, c, t, ts)[:, None]
        neg = G[:, 1:] < -band
        dip = hermite_dips(G + band, Gd, np.diff(tt))
        bad = np.any(neg | dip, axis=0)
        if not np.any(bad):
            return None, None
        k = int(np.argmax(bad))
        # the crossing itself lies after the last point before k at which the failing guards
        # were still at or above zero (a guard in its noise band may have crossed earlier)
        failing = neg[:, k] | dip[:, k]
        above = np.all(G[failing, :k + 1] >= 0, axis=0)
        return (int(np.nonzero(above)[0][-1]) if np.any(above) else k), G

    def predicted_event(self, dae, t, x, z, c, ts):
        """Linear extrapolation of the invariants to their next zero (inf if none approaches)."""
        if not dae.inv.numel():
            return math.inf
        h, hd = self.at(dae, t, x, z, c, ts)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            dt = np.where(hd < 0, -h / hd, np.inf)
        return float(np.min(dt)) if len(dt) else math.inf

    def locate(self, step, dae, ta, Xa, za, tb, c, ts, max_iter=60):
        """Time and state ``(t, X, z, invariant)`` where the first invariant reaches zero in
        ``[ta, tb]``, or None where a suspected dip is not there.

        Illinois (modified regula falsi) on the invariant that crosses first; every estimate is
        checked by integrating from the latest point known to be before the event (``step(t, H,
        X, z) -> (X, z)``), so all evaluations lie on one numerical trajectory. Converged when
        that invariant is within its tolerance of zero, or when the bracket is so short that it
        changes by less. Raises :class:`LocateFailure` when the budget runs out."""
        tol = self.tol * dae.inv_nominal

        def at(t, X, z):
            return self.at(dae, t, X, z, c, ts)

        ha, hda = at(ta, Xa, za)
        Xb, zb = step(ta, tb - ta, Xa, za)
        hb, hdb = at(tb, Xb, zb)
        early = np.nonzero((ha < 0) & (hb < 0))[0]
        if len(early):  # already below zero at ta, within its noise band: the event is there
            return ta, np.asarray(Xa, dtype=float), np.asarray(za, dtype=float), int(early[0])
        if not np.any(hb < 0):
            # a dip between two samples: look at the minimum of the Hermite interpolant
            tm = ta + (tb - ta) * hermite_argmin(ha, hda * (tb - ta), hb, hdb * (tb - ta))
            Xm, zm = step(ta, tm - ta, Xa, za)
            hm, hdm = at(tm, Xm, zm)
            if not np.any(hm < 0):
                return None  # no crossing after all
            tb, Xb, zb, hb, hdb = tm, Xm, zm, hm, hdm
        best = (tb, Xb, zb, int(np.argmin(hb)))
        i, fa, fb, side = None, 0.0, 0.0, 0
        for _ in range(max_iter):
            crossing = np.nonzero(hb < 0)[0]
            ts_ = ta + (tb - ta) * ha[crossing] / (ha[crossing] - hb[crossing])
            j = int(crossing[np.argmin(ts_)])
            if j != i:  # (re)start the iteration on the invariant that crosses first
                i, fa, fb, side = j, ha[j], hb[j], 0
            tstar = (ta * fb - tb * fa) / (fb - fa)
            if not (ta < tstar < tb):
                tstar = 0.5 * (ta + tb)
            Xs, zs = step(ta, tstar - ta, Xa, za)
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
        raise LocateFailure(ta, tb)


def hermite_dips(G, Gd, dt):
    """For each invariant and sample interval: does the cubic Hermite interpolant of ``g`` (values
    ``G``, derivatives ``Gd`` at the samples, spacing ``dt``) dip below zero although both ends
    are positive? Catches a crossing and return between two samples.

    In Hermite form ``p = h00 g0 + h01 g1 + h10 d0 + h11 d1`` with ``h00 + h01 = 1`` (both in
    [0, 1]) and ``|h10|, |h11| <= 4/27``, so ``p >= min(g0, g1) - 4/27 (|d0| + |d1|)``: only the
    intervals where that bound (with a margin for round-off) does not exclude a dip are
    examined."""
    g0, g1 = G[:, :-1], G[:, 1:]
    d0, d1 = Gd[:, :-1] * dt, Gd[:, 1:] * dt
    lo = np.minimum(g0, g1)
    spread = np.abs(d0) + np.abs(d1)
    cand = (lo > 0) & (lo <= 4.0 / 27.0 * spread + 1e-12 * (np.abs(g0) + np.abs(g1) + spread))
    out = np.zeros(lo.shape, dtype=bool)
    if np.any(cand):
        out[cand] = _dips(g0[cand], g1[cand], d0[cand], d1[cand])
    return out


def _dips(g0, g1, d0, d1):
    """:func:`hermite_dips` on flat arrays of intervals."""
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


def hermite_argmin(h0, d0, h1, d1):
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

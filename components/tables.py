"""Interpolation tables of a signal (Modelica.Blocks.Tables): CombiTable1Ds, CombiTable2Ds.

The tables are numeric options (structural, like MSL's ``table`` with ``tableOnFile = false``);
the interpolant is a CasADi SX expression of the inputs (a chain of ``if_else`` choosing the
interval, and a polynomial in it), so exact derivatives flow into the Jacobians and the
sensitivity analysis. ``smoothness``:

- ``"linear"``: piecewise linear (1-D) or bilinear (2-D), MSL ``LinearSegments``;
- ``"continuous_derivative"``: C1, MSL ``ContinuousDerivative``. 1-D: Akima's spline (cubic
  Hermite with Akima's slopes, ends extended by Akima's linear extrapolation of the secants;
  2 points give the straight line). 2-D: bicubic Hermite patches whose node values are the
  table, node slopes the 1-D Akima slopes along each grid line, and cross derivatives the mean
  of the Akima slopes of those slopes in the other direction (not MSL's bivariate Akima
  method; on each grid line the surface is the 1-D Akima spline of that line).

``extrapolation`` outside the abscissae: ``"hold_last_point"`` (the value at the nearest end,
MSL ``HoldLastPoint``) or ``"linear"`` (first-order Taylor extension at the nearest end with the
interpolant's end derivative, MSL ``LastTwoPoints``; for ``linear`` smoothness the line through
the last two points). MSL's ``Periodic`` and ``NoExtrapolation`` are not provided.

A kink of a ``linear`` table is not an event (as in MSL, where only time tables generate
events): the integrator's error control steps across it; prefer ``continuous_derivative`` for an
input that crosses knots often.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from gearlib import Component, Option, RealInput, RealOutput
from gearlib.errors import ParameterError

__all__ = ["akima_slopes", "CombiTable1Ds", "CombiTable2Ds"]

SMOOTHNESS = ("linear", "continuous_derivative")
EXTRAPOLATION = ("hold_last_point", "linear")


def akima_slopes(x, y):
    """Akima's node slopes of the points ``(x[i], y[i])`` (``x`` strictly increasing)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    m = np.diff(y) / np.diff(x)
    if len(m) == 1:
        return np.array([m[0], m[0]])
    ext = np.empty(len(m) + 4)
    ext[2:-2] = m
    ext[1] = 2 * m[0] - m[1]
    ext[0] = 2 * ext[1] - m[0]
    ext[-2] = 2 * m[-1] - m[-2]
    ext[-1] = 2 * ext[-2] - m[-1]
    w_left = np.abs(ext[3:] - ext[2:-1])   # |m_{i+1} - m_i| weighs m_{i-1}
    w_right = np.abs(ext[1:-2] - ext[:-3])  # |m_{i-1} - m_{i-2}| weighs m_i
    left, right = ext[1:-2], ext[2:-1]
    den = w_left + w_right
    safe = np.where(den > 0, den, 1.0)
    return np.where(den > 0, (w_left * left + w_right * right) / safe, 0.5 * (left + right))


def _node_slopes(x, y, smoothness):
    if smoothness == "linear":
        return None
    return akima_slopes(x, y)


def _choose(u, knots, rows):
    """The row of ``rows`` (one per interval of ``knots``) of the interval holding ``u``."""
    out = ca.SX(ca.DM(rows[-1]))
    for k in range(len(rows) - 2, -1, -1):
        out = ca.if_else(u < float(knots[k + 1]), ca.SX(ca.DM(rows[k])), out)
    return out


_M = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [-3, 3, -2, -1], [2, -2, 1, 1]])


def _cubic_rows(x, y, d):
    """Per interval: ``[x_k, h_k, a0..a3]`` of ``y = sum a_p s^p``, ``s = (u - x_k) / h_k``."""
    rows = []
    for k in range(len(x) - 1):
        h = x[k + 1] - x[k]
        if d is None:
            a = [y[k], y[k + 1] - y[k], 0.0, 0.0]
        else:
            a = list(_M @ np.array([y[k], y[k + 1], h * d[k], h * d[k + 1]]))
        rows.append([x[k], h] + a)
    return rows


def _extend(value_and_grad, u, lo, hi, extrapolation):
    """Evaluate at the inputs clamped into the table, then extend (see module docstring)."""
    c = [ca.fmin(ca.fmax(ui, a), b) for ui, a, b in zip(u, lo, hi, strict=True)]
    val, grads, cross = value_and_grad(c)
    if extrapolation == "hold_last_point":
        return val
    du = [ui - ci for ui, ci in zip(u, c, strict=True)]
    out = val + sum(g * d for g, d in zip(grads, du, strict=True))
    if cross is not None:
        out = out + cross * du[0] * du[1]
    return out


class _Table(Component):
    """Options and validation shared by the tables."""

    table = Option(None, "the table (a list of rows; see the class docstring)")
    smoothness = Option("linear", "interpolation: 'linear' or 'continuous_derivative' (C1)",
                        choices=SMOOTHNESS)
    extrapolation = Option("hold_last_point", "outside the table: 'hold_last_point' or 'linear'",
                           choices=EXTRAPOLATION)

    def _array(self, min_rows, min_cols):
        tab = self.table
        where = f"{self.describe()}: option table"
        if tab is None:
            raise ParameterError(f"{where} is required (a list of rows of numbers)")
        try:
            a = np.array(tab, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"{where} must be a rectangular list of rows of numbers "
                                 f"(all rows the same length)") from None
        if a.ndim != 2 or a.shape[0] < min_rows or a.shape[1] < min_cols:
            raise ParameterError(f"{where} must be a matrix with at least {min_rows} rows and "
                                 f"{min_cols} columns, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            i, j = np.argwhere(~np.isfinite(a))[0]
            raise ParameterError(f"{where}[{i}][{j}] = {a[i, j]} is not finite; give a number")
        return a

    def _increasing(self, x, what):
        bad = np.nonzero(np.diff(x) <= 0)[0]
        if len(bad):
            k = int(bad[0])
            raise ParameterError(f"{self.describe()}: option table: the {what} must be strictly "
                                 f"increasing, but {x[k]:g} is followed by {x[k + 1]:g}; sort "
                                 f"the table and remove repeated abscissae")


class CombiTable1Ds(_Table):
    """1-D table of one input (MSL ``Tables.CombiTable1Ds``).

    ``table``: rows ``[u_i, v_i2, v_i3, ...]``, at least two rows, ``u_i`` strictly increasing.
    ``columns``: the 1-based table columns to interpolate, one output each: ports ``y1``, ``y2``,
    ... (``tab.y1``, or ``tab["y1"]`` to connect). Interpolation and extrapolation: module
    docstring.

    Parameters:
        table: The table (a list of rows; see the class docstring). Build-time option; default
            `None`.
        smoothness: Interpolation: 'linear' or 'continuous_derivative' (C1). Build-time option;
            one of `'linear'`, `'continuous_derivative'`; default `'linear'`.
        extrapolation: Outside the table: 'hold_last_point' or 'linear'. Build-time option; one
            of `'hold_last_point'`, `'linear'`; default `'hold_last_point'`.
        columns: 1-based indices of the interpolated table columns. Build-time option; default
            `(2,)`.

    Ports:
        - `u` (RealInput, 1): abscissa; must be connected.
        - `y1`, `y2`, ... (RealOutput, the unit of the table's columns): one output per entry of
            `columns`, in order.
    """

    columns = Option((2,), "1-based indices of the interpolated table columns")
    u = RealInput("1", "abscissa")

    def build(self):
        a = self._array(2, 2)
        self._increasing(a[:, 0], "abscissae (first column)")
        cols = self.columns
        if (isinstance(cols, (int, str)) or not len(cols)
                or not all(isinstance(c, int) and 2 <= c <= a.shape[1] for c in cols)):
            raise ParameterError(f"{self.describe()}: option columns = {cols!r} must be a "
                                 f"non-empty list of column indices in 2..{a.shape[1]} (1-based, "
                                 f"as MSL; column 1 holds the abscissae)")
        self.data = a
        for k, c in enumerate(cols):
            spec = RealOutput("1", f"interpolated table column {c}")
            spec.name = f"y{k + 1}"
            self._ports[spec.name] = spec.make(self, spec.name)

    def __getattr__(self, name):
        ports = self.__dict__.get("_ports", {})
        if name in ports:
            return ports[name].var("").sym
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    def interpolant(self, u, column):
        """The interpolant of the 1-based ``column`` at ``u`` (an SX expression)."""
        x, y = self.data[:, 0], self.data[:, column - 1]
        rows = _cubic_rows(x, y, _node_slopes(x, y, self.smoothness))

        def value_and_grad(c):
            r = _choose(c[0], x, rows)
            s = (c[0] - r[0]) / r[1]
            val = r[2] + s * (r[3] + s * (r[4] + s * r[5]))
            slope = (r[3] + s * (2 * r[4] + 3 * s * r[5])) / r[1]
            return val, [slope], None

        return _extend(value_and_grad, [u], [x[0]], [x[-1]], self.extrapolation)

    def equations(self):
        return [self._ports[f"y{k + 1}"].var("").sym == self.interpolant(self.u, c)
                for k, c in enumerate(self.columns)]


class CombiTable2Ds(_Table):
    """2-D table of two inputs (MSL ``Tables.CombiTable2Ds``), e.g. an engine torque map over
    speed and throttle.

    ``table``: MSL's layout, ``table[0][0]`` unused, ``table[0][1:]`` the ``u2`` abscissae,
    ``table[1:][0]`` the ``u1`` abscissae (both strictly increasing, at least two each),
    ``table[i][j]`` the value at ``(u1_i, u2_j)``. Interpolation (bilinear or C1 bicubic) and
    extrapolation: module docstring.

    Parameters:
        table: The table (a list of rows; see the class docstring). Build-time option; default
            `None`.
        smoothness: Interpolation: 'linear' or 'continuous_derivative' (C1). Build-time option;
            one of `'linear'`, `'continuous_derivative'`; default `'linear'`.
        extrapolation: Outside the table: 'hold_last_point' or 'linear'. Build-time option; one
            of `'hold_last_point'`, `'linear'`; default `'hold_last_point'`.

    Ports:
        - `u1` (RealInput, 1): first abscissa (rows); must be connected.
        - `u2` (RealInput, 1): second abscissa (columns); must be connected.
        - `y` (RealOutput, 1): interpolated value.
    """

    u1 = RealInput("1", "first abscissa (rows)")
    u2 = RealInput("1", "second abscissa (columns)")
    y = RealOutput("1", "interpolated value")

    def build(self):
        a = self._array(3, 3)
        self._increasing(a[1:, 0], "u1 abscissae (first column below the corner)")
        self._increasing(a[0, 1:], "u2 abscissae (first row after the corner)")
        self.x1, self.x2, self.f = a[1:, 0], a[0, 1:], a[1:, 1:]

    def _nodes(self):
        """Node derivatives ``fx, fy, fxy`` (zeros for bilinear patches)."""
        f, x1, x2 = self.f, self.x1, self.x2
        if self.smoothness == "linear":
            z = np.zeros_like(f)
            return z, z, z
        fx = np.column_stack([akima_slopes(x1, f[:, j]) for j in range(len(x2))])
        fy = np.vstack([akima_slopes(x2, f[i, :]) for i in range(len(x1))])
        fxy = 0.5 * (np.vstack([akima_slopes(x2, fx[i, :]) for i in range(len(x1))])
                     + np.column_stack([akima_slopes(x1, fy[:, j]) for j in range(len(x2))]))
        return fx, fy, fxy

    def _cells(self):
        """``cells[i][j]``: ``[x1_i, h_i, x2_j, k_j, alpha (16, row-major)]``."""
        fx, fy, fxy = self._nodes()
        f, x1, x2 = self.f, self.x1, self.x2
        cells = []
        for i in range(len(x1) - 1):
            h = x1[i + 1] - x1[i]
            row = []
            for j in range(len(x2) - 1):
                k = x2[j + 1] - x2[j]
                I, J = (i, i + 1), (j, j + 1)
                if self.smoothness == "linear":
                    alpha = np.zeros((4, 4))
                    alpha[0, 0] = f[i, j]
                    alpha[1, 0] = f[i + 1, j] - f[i, j]
                    alpha[0, 1] = f[i, j + 1] - f[i, j]
                    alpha[1, 1] = f[i + 1, j + 1] - f[i + 1, j] - f[i, j + 1] + f[i, j]
                else:
                    F = np.block([[f[np.ix_(I, J)], k * fy[np.ix_(I, J)]],
                                  [h * fx[np.ix_(I, J)], h * k * fxy[np.ix_(I, J)]]])
                    alpha = _M @ F @ _M.T
                row.append([x1[i], h, x2[j], k] + list(alpha.ravel()))
            cells.append(row)
        return cells

    def interpolant(self, u1, u2):
        """The interpolant at ``(u1, u2)`` (an SX expression)."""
        cells = self._cells()

        def value_and_grad(c):
            per_j = [_choose(c[0], self.x1, [cells[i][j] for i in range(len(cells))])
                     for j in range(len(cells[0]))]
            r = per_j[-1]
            for j in range(len(per_j) - 2, -1, -1):
                r = ca.if_else(c[1] < float(self.x2[j + 1]), per_j[j], r)
            a, b = (c[0] - r[0]) / r[1], (c[1] - r[2]) / r[3]
            A = ca.reshape(r[4:20], 4, 4).T  # alpha[p, q]
            pa = ca.vertcat(1, a, a ** 2, a ** 3)
            pb = ca.vertcat(1, b, b ** 2, b ** 3)
            da = ca.vertcat(0, 1, 2 * a, 3 * a ** 2) / r[1]
            db = ca.vertcat(0, 1, 2 * b, 3 * b ** 2) / r[3]
            val = ca.mtimes([pa.T, A, pb])
            return (val, [ca.mtimes([da.T, A, pb]), ca.mtimes([pa.T, A, db])],
                    ca.mtimes([da.T, A, db]))

        return _extend(value_and_grad, [u1, u2], [self.x1[0], self.x2[0]],
                       [self.x1[-1], self.x2[-1]], self.extrapolation)

    def equations(self):
        return [self.y == self.interpolant(self.u1, self.u2)]

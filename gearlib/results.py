"""Simulation results: signals by hierarchical name, units, modes, the event log, CSV and plots."""
from __future__ import annotations

import csv
import os
from dataclasses import dataclass

import numpy as np

MODE_NAMES = {-1: "backward", 0: "stuck", 1: "forward", 2: "free"}


@dataclass(frozen=True)
class Event:
    """One mode switch of one component."""
    time: float
    component: str
    from_mode: int
    to_mode: int


class Results:
    """Results of a simulation.

    ``res["J1.w"]`` is the signal of that variable at ``res.time``; ``res["clutch.mode"]`` the
    mode code (MSL: -1 backward, 0 stuck, 1 forward, 2 free). At an event the time appears twice,
    with the values just before and just after the switch.
    """

    def __init__(self, time, values, names, units, modes, mode_names, events, descriptions=None,
                 parameters=None, stats=None, complete=True, message=""):
        self.time = np.asarray(time, dtype=float)
        self._values = np.asarray(values, dtype=float).reshape(len(self.time), len(names))
        self.names = list(names)
        self._index = {n: k for k, n in enumerate(self.names)}
        self.units = dict(units)
        self.descriptions = dict(descriptions or {})
        self._modes = np.asarray(modes, dtype=int).reshape(len(self.time), len(mode_names))
        self.mode_names = list(mode_names)
        self._mode_index = {n: k for k, n in enumerate(self.mode_names)}
        self.events = list(events)
        self.parameters = dict(parameters or {})
        self.stats = dict(stats or {})
        self.complete = complete
        self.message = message
        self._derived = {}

    # ---- access -----------------------------------------------------------------------------
    def __getitem__(self, name):
        if name in self._index:
            return self._values[:, self._index[name]]
        if name.endswith(".mode") and name[:-5] in self._mode_index:
            return self._modes[:, self._mode_index[name[:-5]]]
        if name in self._derived:
            return self._derived[name]
        if name in ("time", "time_s"):
            return self.time
        raise KeyError(f"no signal {name!r} in the results" + _close(name, self.names))

    def __contains__(self, name):
        try:
            self[name]
            return True
        except KeyError:
            return False

    def add_signal(self, name, values, unit="", description=""):
        """Attach a derived signal (same time base)."""
        values = np.asarray(values, dtype=float)
        if values.shape != self.time.shape:
            raise ValueError(f"signal {name!r} has shape {values.shape}, expected {self.time.shape}")
        self._derived[name] = values
        self.units[name] = unit
        if description:
            self.descriptions[name] = description

    def signals(self):
        return self.names + [n + ".mode" for n in self.mode_names] + list(self._derived)

    def unit(self, name):
        return self.units.get(name, "")

    def at(self, name, t):
        """Value of a signal at time ``t`` (linear interpolation; at an event, the value after)."""
        y = self[name]
        k = np.searchsorted(self.time, t, side="right")
        if k <= 0:
            return float(y[0])
        if k >= len(self.time):
            return float(y[-1])
        t0, t1 = self.time[k - 1], self.time[k]
        if t1 == t0:
            return float(y[k])
        return float(y[k - 1] + (y[k] - y[k - 1]) * (t - t0) / (t1 - t0))

    def final(self, name):
        return float(self[name][-1])

    @property
    def t_end(self):
        return float(self.time[-1])

    def event_times(self, component=None, to_mode=None):
        return np.array([e.time for e in self.events
                         if (component is None or e.component == component)
                         and (to_mode is None or e.to_mode == to_mode)])

    # ---- output -----------------------------------------------------------------------------
    def to_csv(self, path, columns=None, header_units=False):
        """Write ``time_s`` then the given columns (default: all signals).

        ``header_units``: name each column with a unit as ``name [unit]`` (``J1.w [rad/s]``);
        columns without a unit (mode codes) keep their plain name."""
        columns = list(columns) if columns is not None else self.signals()
        data = [self.time] + [self[c] for c in columns]
        header = [f"{c} [{self.unit(c)}]" if header_units and self.unit(c) else c for c in columns]
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w", newline="") as fh:
            csv.writer(fh).writerow(["time_s"] + header)
            for k0 in range(0, len(self.time), _CSV_ROWS):
                cols = [_strings(np.asarray(d)[k0:k0 + _CSV_ROWS]) for d in data]
                fh.write("\n".join(map(",".join, zip(*cols))) + "\n")
        return path

    def events_to_csv(self, path):
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time_s", "component", "from_mode", "to_mode"])
            for e in self.events:
                w.writerow([repr(float(e.time)), e.component, e.from_mode, e.to_mode])
        return path

    def plot(self, *names, ax=None, show=False):
        """Quick plot of signals against time; returns the matplotlib figure."""
        import matplotlib
        if not show:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        names = names or tuple(self.names[:6])
        if ax is None:
            fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 2.0 * len(names) + 0.6),
                                     squeeze=False)
            axes = axes[:, 0]
        else:
            fig, axes = ax.figure, [ax] * len(names)
        for a, n in zip(axes, names):
            a.plot(self.time, self[n], lw=1.0)
            u = self.unit(n)
            a.set_ylabel(f"{n} [{u}]" if u else n, fontsize=8)
            a.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time [s]")
        fig.tight_layout()
        if show:
            plt.show()
        return fig

    def __repr__(self):
        state = "complete" if self.complete else f"partial ({self.message})"
        return (f"<Results t=[{self.time[0]:g}, {self.time[-1]:g}] s, {len(self.time)} samples, "
                f"{len(self.names)} signals, {len(self.events)} events, {state}>")


#: rows formatted at a time by to_csv
_CSV_ROWS = 5000


def _strings(col):
    """The CSV text of a column: integers and integral floats without a decimal point,
    other floats as their shortest round-trip repr."""
    if np.issubdtype(col.dtype, np.integer):
        return list(map(str, col.tolist()))
    out = list(map(repr, col.tolist()))
    with np.errstate(invalid="ignore"):
        integral = np.nonzero((col == np.floor(col)) & (np.abs(col) < 1e15))[0]
    for i, v in zip(integral.tolist(), col[integral].tolist()):
        out[i] = str(int(v))  # -0.0 too becomes "0"
    return out


def _close(name, names):
    import difflib
    c = difflib.get_close_matches(name, names, n=3)
    return f"; did you mean {', '.join(c)}?" if c else ""

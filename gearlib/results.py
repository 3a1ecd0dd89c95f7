"""Simulation results: signals by hierarchical name, units, modes, the event log, CSV and plots."""
from __future__ import annotations

import csv
import os
from dataclasses import dataclass

import numpy as np
import orjson

from .errors import GearlibError, did_you_mean
from .expressions import evaluate, is_expression
from .expressions import names as expression_names
from .samples import CHUNK_ROWS, Samples

MODE_NAMES = {-1: "backward", 0: "stuck", 1: "forward", 2: "free"}

#: results with at most this many values (samples x signals) are evaluated whole at the first
#: access; larger ones a signal at a time, as they are asked for
EAGER_VALUES = 1 << 22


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
    mode code (MSL: -1 backward, 0 stuck, 1 forward, 2 free; ``mode_labels`` names each
    component's codes). An expression of signals is a signal too:
    ``res["clutch.tau*clutch.w_rel"]`` (:mod:`gearlib.expressions`). At an event the time
    appears twice, with the values just before and just after the switch.

    Units are SI (``res.unit(name)``), signs the model's: angles and speeds are positive about
    the model's axis of rotation, a flange's cut torque is positive into the component, and
    each variable's description (``res.descriptions``) says what it measures.

    ``values`` is a ``(samples, signals)`` array, or the run's :class:`~gearlib.samples.Samples`:
    then a signal is evaluated when it is first asked for (all of them at once when the results
    are small, see ``EAGER_VALUES``) and kept.
    """

    def __init__(self, time, values, names, units, modes, mode_names, events, descriptions=None,
                 parameters=None, stats=None, complete=True, message="", mode_labels=None):
        self.time = np.asarray(time, dtype=float)
        self.names = list(names)
        self._index = {n: k for k, n in enumerate(self.names)}
        if isinstance(values, Samples):
            self._source, self._matrix = values, None
        else:
            self._source = None
            self._matrix = np.asarray(values, dtype=float).reshape(len(self.time), len(names))
        self._columns = {}
        self.units = dict(units)
        self.descriptions = dict(descriptions or {})
        self._modes = np.asarray(modes).reshape(len(self.time), len(mode_names))
        self.mode_names = list(mode_names)
        self._mode_index = {n: k for k, n in enumerate(self.mode_names)}
        #: component -> {mode code: mode name}
        self.mode_labels = {n: dict(v) for n, v in (mode_labels or {}).items()}
        self.events = list(events)
        self.parameters = dict(parameters or {})
        self.stats = dict(stats or {})
        self.complete = complete
        self.message = message
        #: what the run recorded for sensitivities (a :class:`gearlib.simulate.Tape`), or None
        self.tape = None
        self._derived = {}

    def _column(self, j):
        if self._matrix is None and j not in self._columns:
            if len(self.time) * len(self.names) <= EAGER_VALUES:
                self._matrix = self._source.rows(0, len(self.time), list(range(len(self.names))))
                self._source, self._columns = None, {}
            else:
                self._columns[j] = self._source.rows(0, len(self.time), [j])[:, 0]
        return self._matrix[:, j] if self._matrix is not None else self._columns[j]

    def values(self, columns=None):
        """The signals ``columns`` (default: every variable) as a ``(samples, columns)`` array."""
        names = self.names if columns is None else list(columns)
        return np.column_stack([self[n] for n in names]) if names else np.zeros((len(self.time), 0))

    def __getstate__(self):  # a pickled copy carries values, not the functions that make them
        state = dict(self.__dict__)
        if self._matrix is None:
            state["_matrix"] = self._source.rows(0, len(self.time), list(range(len(self.names))))
            state["_source"], state["_columns"] = None, {}
        return state

    # ---- access -----------------------------------------------------------------------------
    def __getitem__(self, name):
        if name in self._index:
            return self._column(self._index[name])
        if name.endswith(".mode") and name[:-5] in self._mode_index:
            return self._modes[:, self._mode_index[name[:-5]]].astype(np.int64)
        if name in self._derived:
            return self._derived[name]
        if name in ("time", "time_s"):
            return self.time
        if is_expression(name):
            return np.broadcast_to(np.asarray(evaluate(name, self.__getitem__), dtype=float),
                                   self.time.shape).copy()
        raise KeyError(f"no signal {name!r} in the results" + did_you_mean(name, self.signals()))

    def __contains__(self, name):
        if is_expression(name):
            try:
                return all(n in self for n in expression_names(name))
            except GearlibError:  # not a readable expression
                return False
        return (name in self._index or name in self._derived or name in ("time", "time_s")
                or (name.endswith(".mode") and name[:-5] in self._mode_index))

    def add_signal(self, name, values, unit="", description=""):
        """Attach a derived signal (same time base; integer values, such as mode codes, stay
        integers)."""
        values = np.asarray(values)
        if not np.issubdtype(values.dtype, np.integer):
            values = values.astype(float)
        if values.shape != self.time.shape:
            raise ValueError(f"signal {name!r} has shape {values.shape}, expected {self.time.shape}")
        self._derived[name] = values
        self.units[name] = unit
        if description:
            self.descriptions[name] = description

    def signals(self):
        return self.names + [n + ".mode" for n in self.mode_names] + list(self._derived)

    def unit(self, name):
        """The SI unit of a signal ("" for mode codes, counts and expressions)."""
        return self.units.get(name, "")

    def description(self, name):
        """What a signal measures, with its sign convention."""
        if name.endswith(".mode") and name[:-5] in self._mode_index and name not in self._derived:
            codes = self.mode_labels.get(name[:-5]) or MODE_NAMES
            return "mode code: " + ", ".join(f"{c} {n}" for c, n in sorted(codes.items()))
        if is_expression(name):
            return "expression of the signals " + ", ".join(expression_names(name))
        text = self.descriptions.get(name, "")
        if self.unit(name) in ("rad", "rad/s", "rad/s2") and "positive" not in text and text:
            text += " (positive about the model's axis of rotation)"
        return text

    def mode_label(self, component, code):
        """The name of mode ``code`` of ``component`` (``"stuck"``)."""
        return self.mode_labels.get(component, MODE_NAMES).get(int(code), str(code))

    def select(self, patterns):
        """The signal names matching the glob ``patterns``, in the order of :meth:`signals`:
        ``*`` matches within a name part (``clutch_*.tau``: ``clutch_low.tau``, not
        ``clutch_low.flange_a.tau``), ``**`` across dots (``**.tau``: every torque), ``?`` one
        character. A pattern that matches nothing is a GearlibError."""
        every, out = self.signals(), []
        for pat in patterns:
            rx = _glob(pat)
            hits = [n for n in every if rx.fullmatch(n)]
            if not hits:
                raise GearlibError(f"--signals {pat!r}: no signal matches"
                                   + did_you_mean(pat, every)
                                   + " (globs: * within a name part, ** across dots, ? one "
                                     "character)")
            out += [n for n in hits if n not in out]
        return out

    def resample(self, times) -> "Results":
        """These results at ``times`` (increasing, within the run): each signal linearly
        interpolated between its samples, at an event the value after it (as :meth:`at`); mode
        codes those in force at each time. A uniform grid: ``res.resample(np.arange(0, T, dt))``."""
        t = np.asarray(times, dtype=float)
        if t.ndim != 1 or not len(t) or np.any(np.diff(t) < 0) or t[0] < self.time[0] - 1e-12 \
                or t[-1] > self.time[-1] + 1e-9 * max(1.0, abs(self.time[-1])):
            raise GearlibError(f"resample: the times must increase within the run "
                               f"[{self.time[0]:g}, {self.time[-1]:g}] s")
        pos = _positions(self.time, t)
        before = np.maximum(pos[0] - 1, 0)  # the sample at or before each time
        vals = np.column_stack([_values(self[n], pos) for n in self.names]) if self.names \
            else np.zeros((len(t), 0))
        modes = self._modes[before]
        out = Results(t, vals, self.names, self.units, modes, self.mode_names, self.events,
                      self.descriptions, self.parameters, self.stats, self.complete, self.message,
                      self.mode_labels)
        for n, v in self._derived.items():  # integer signals (codes) are held, not interpolated
            held = np.issubdtype(v.dtype, np.integer)
            out._derived[n] = v[before] if held else _values(v, pos)
        return out

    def to_pandas(self, columns=None):
        """A pandas DataFrame of the signals ``columns`` (default: all), indexed by time [s];
        ``df.attrs["units"]`` and ``df.attrs["descriptions"]`` hold units and descriptions
        (needs pandas: ``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError:
            raise GearlibError("to_pandas needs pandas: pip install pandas") from None
        names = list(columns) if columns is not None else self.signals()
        df = pd.DataFrame({n: self[n] for n in names}, index=pd.Index(self.time, name="time_s"))
        df.attrs["units"] = {n: self.unit(n) for n in names}
        df.attrs["descriptions"] = {n: self.description(n) for n in names}
        return df

    def at(self, name, t):
        """Value of a signal at time ``t`` (linear interpolation; at an event, the value after)."""
        return float(_values(self[name], _positions(self.time, np.array([float(t)])))[0])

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
        """Write ``time_s`` then the given columns (default: all signals), floats as their
        shortest round-trip decimal, mode codes as integers.

        ``header_units``: name each column with a unit as ``name [unit]`` (``J1.w [rad/s]``);
        columns without a unit (mode codes, dimensionless signals) keep their plain name."""
        columns = list(columns) if columns is not None else self.signals()
        for c in columns:
            if c not in self:
                self[c]  # raises the KeyError that names it
        header = [f"{c} [{self.unit(c)}]" if header_units and self.unit(c) not in ("", "1") else c
                  for c in columns]
        return _write(path, header, len(self.time),
                      lambda k0, k1: [self.time[k0:k1]] + self._chunk(columns, k0, k1))

    def _chunk(self, columns, k0, k1):
        """Rows ``k0:k1`` of ``columns``, evaluating those not yet kept without keeping them."""
        out, todo = [], []
        for c in columns:
            j = self._index.get(c)
            if j is not None and self._matrix is None and j not in self._columns:
                todo.append(j)
                out.append(None)
            elif c.endswith(".mode") and c[:-5] in self._mode_index and c not in self._derived:
                out.append(self._modes[k0:k1, self._mode_index[c[:-5]]])
            else:
                out.append(self[c][k0:k1])
        if todo:
            fresh = iter(self._source.rows(k0, k1, todo).T)
            out = [next(fresh) if o is None else o for o in out]
        return out

    def events_to_csv(self, path):
        """Write the mode switches: time, component, the mode codes and their names."""
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time_s", "component", "from_mode", "to_mode", "from_mode_name",
                        "to_mode_name"])
            for e in self.events:
                w.writerow([repr(float(e.time)), e.component, e.from_mode, e.to_mode,
                            self.mode_label(e.component, e.from_mode),
                            self.mode_label(e.component, e.to_mode)])
        return path

    def columns_to_csv(self, path, columns):
        """Write what each CSV column is: its name, unit and description with sign."""
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["column", "unit", "description"])
            w.writerow(["time_s", "s", "time"])
            for c in columns:
                w.writerow([c, self.unit(c), self.description(c)])
        return path

    def plot(self, *names, ax=None, show=False, title=None, events=True):
        """Plot signals against time, one panel each (``res.plot("J1.w", "J2.w")`` or a list);
        a signal denser than the pixels is drawn as its min/max envelope, mode switches as
        labelled lines (:mod:`gearlib.plotting`). Returns the matplotlib figure."""
        import matplotlib
        if not show:
            matplotlib.use("Agg", force=False)
        from .plotting import plot_results
        if len(names) == 1 and isinstance(names[0], (list, tuple)):
            names = tuple(names[0])
        names = names or tuple(self.names[:6])
        for n in names:
            if not isinstance(n, str):
                raise GearlibError(f"plot: signal names are strings, got {n!r}")
            self[n]  # an unknown name is a KeyError that names it
        fig = plot_results(self, list(names), ax=ax, title=title, events=events)
        if show:
            import matplotlib.pyplot as plt
            plt.show()
        return fig

    def __repr__(self):
        state = "complete" if self.complete else f"partial ({self.message})"
        return (f"<Results t=[{self.time[0]:g}, {self.time[-1]:g}] s, {len(self.time)} samples, "
                f"{len(self.names)} signals, {len(self.events)} events, {state}>")


#: rows formatted at a time by to_csv
_CSV_ROWS = CHUNK_ROWS // 16


def _glob(pattern):
    """The regular expression of a signal glob (see :meth:`Results.select`)."""
    import re
    parts = re.split(r"(\*\*|\*|\?)", pattern)
    table = {"**": ".*", "*": "[^.]*", "?": "[^.]"}
    return re.compile("".join(table.get(p, re.escape(p)) for p in parts))


def _positions(time, t):
    """Where the times ``t`` fall among the samples ``time`` (see :func:`_values`): the index
    ``k`` of the sample after each (``time[k-1] <= t < time[k]``), the clipped pair's index, and
    each time's offset from the sample before and that pair's span."""
    k = np.searchsorted(time, t, side="right")
    n = len(time)
    kk = np.clip(k, 1, max(n - 1, 1))
    if n < 2:
        return k, kk, np.zeros(len(t)), np.zeros(len(t))
    return k, kk, t - time[kk - 1], time[kk] - time[kk - 1]


def _values(y, pos):
    """``y`` at the positions ``pos``: linear between samples, at an event (two samples at one
    time) the value after, held beyond the ends."""
    y = np.asarray(y, dtype=float)
    k, kk, dt, span = pos
    if len(y) < 2:
        return np.full(len(k), y[0] if len(y) else np.nan)
    out = y[kk - 1] + (y[kk] - y[kk - 1]) * dt / np.where(span > 0, span, 1.0)
    out = np.where(span > 0, out, y[kk])
    return np.where(k <= 0, y[0], np.where(k >= len(y), y[-1], out))


def write_columns(path, time, columns):
    """Write ``time_s`` and the arrays of the dict ``columns`` (name -> array) as CSV, floats as
    their shortest round-trip decimal, integer arrays as integers."""
    cols = [np.asarray(time)] + [np.asarray(v) for v in columns.values()]
    return _write(path, list(columns), len(cols[0]), lambda k0, k1: [c[k0:k1] for c in cols])


def _write(path, header, n, rows):
    """CSV of ``n`` rows, ``rows(k0, k1)`` giving the columns (time first) of rows k0:k1."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "wb") as fh:
        fh.write((",".join(_csv_quote(h) for h in ["time_s"] + list(header)) + "\n").encode())
        for k0 in range(0, n, _CSV_ROWS):
            fh.write(_csv_rows(rows(k0, min(n, k0 + _CSV_ROWS))))
    return path


def _csv_quote(text):
    return f'"{text}"' if any(ch in text for ch in ',"\n') else text


def _csv_rows(cols):
    """CSV lines (bytes) of equally long columns: runs of float and of integer columns are
    formatted a run at a time by orjson (shortest round-trip decimals)."""
    runs = []  # (is_integer, [columns])
    for c in cols:
        c = np.asarray(c)
        integer = np.issubdtype(c.dtype, np.integer)
        if runs and runs[-1][0] == integer:
            runs[-1][1].append(c)
        else:
            runs.append((integer, [c]))
    parts = [_lines(np.column_stack(cs).astype(np.int64 if integer else float))
             for integer, cs in runs]
    if len(parts) == 1:
        return b"\n".join(parts[0]) + b"\n"
    return b"\n".join(map(b",".join, zip(*parts, strict=True))) + b"\n"


def _lines(block):
    """The CSV lines of a 2-D array, one per row."""
    if block.dtype.kind == "f" and not np.all(np.isfinite(block)):
        return [",".join(row).encode() for row in zip(*(_strings(c) for c in block.T), strict=True)]
    text = orjson.dumps(np.ascontiguousarray(block), option=orjson.OPT_SERIALIZE_NUMPY)
    return text[2:-2].split(b"],[")


def _strings(col):
    """Text of a float column with non-finite values (``nan``, ``inf``): repr of each."""
    return list(map(repr, col.tolist()))



""":func:`sweep`: the Python API of ``gearlib sweep`` (the command line calls it)."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

from ..errors import GearlibError, did_you_mean
from . import design as designs
from .execute import batch_size, check_stop, executor, stop_on_signals
from .metrics import resolve, values
from .progress import Progress
from .store import Store
from .study import _PREPARED, Study, cache_key

#: seconds between writes of the rows that arrived to the sweep's folder
FLUSH_SECONDS = 5.0


def sweep(system, *, scenario=None, grid=(), sample=(), samples=None, design="mc", seed=0,
          metrics=(), gradients=False, sets=(), t_end=None, rtol=None, out=None, resume=False,
          workers=None, scheduler=None, batch=None, progress=None, figures=True):
    """Run ``system`` (a name ``gearlib list`` shows, or a model file ``path.py:FUNCTION``) at
    every point of a design and return the table (a pandas DataFrame, one row per run).

    ``grid``: ``NAME=START:STOP:N[unit]`` strings (full factorial); ``sample``:
    ``NAME=DIST(ARGS)[unit]`` strings drawn by ``design`` ("mc", "lhs" or "sobol") with
    ``samples`` points and ``seed`` (:mod:`gearlib.sweeps.design`); ``metrics``: named
    metrics of the system or outputs in the grammar of ``gearlib sensitivity --of`` (default:
    every named metric); ``gradients``: also the exact derivatives of the functional metrics
    w.r.t. the inputs; ``sets``: fixed ``NAME=VALUE[unit]`` settings; ``t_end`` [s], ``rtol``.
    ``workers``: 0 runs here, N a ``LocalCluster`` of N processes (default: one per core);
    ``scheduler``: the address of an existing Dask cluster, or a ``distributed.Client`` of
    this process (one client a process: pass yours rather than its address). ``out``: a folder for
    ``sweep.parquet``, ``sweep.csv``, ``sweep.json``, the parts and the figures; ``resume``
    continues the sweep in ``out``, making only the runs that have no row. ``batch``: runs per
    task (default: :func:`gearlib.sweeps.execute.batch_size`); ``progress``: a callable given
    a :class:`gearlib.sweeps.progress.Progress` after every batch (default: a progress line on
    stderr; False for none).

    Columns: ``run``, the inputs (declared units), the metrics, ``d(METRIC)/d(INPUT)`` with
    ``gradients``, ``status`` ("ok" or "failed"), ``error``, ``wall_s``, ``worker``. A failed
    run is a row with its error and NaN metrics; a metric that does not occur in a run (a
    crossing that never happens) is NaN with status "ok".
    """
    prep = _prepare(system, scenario, grid, sample, samples, design, seed, metrics, gradients,
                    sets, t_end, rtol)
    study, pts = prep.study, prep.points
    store = Store(out) if out is not None else None
    with executor(workers, scheduler) as (run, n_workers):  # (unreachable: nothing written)
        done = store.open(prep.definition, resume) if store else set()
        todo = [(i, p) for i, p in enumerate(pts) if i not in done]
        cost = prep.seconds * (5 if gradients else 1)  # (forward sensitivities: 4-8 runs' worth)
        size = batch or batch_size(len(todo), n_workers, cost)
        batches = [todo[i:i + size] for i in range(0, len(todo), size)]
        prog = Progress(len(pts), len(done), _failed(store, done), quiet=progress is not None)
        rows = _Collector(store, prog, progress)
        _PREPARED.clear()
        _PREPARED[cache_key(study)] = prep.prepared  # runs made here reuse the pilot's
        try:
            with stop_on_signals():
                run(study, batches, rows.add)
        finally:
            rows.flush()
            table = _table(store, rows.kept)
            if store is not None:
                store.finish(table)
    if store is not None and figures:
        from .figures import write_figures
        write_figures(table, study, prep.definition, store.folder)
    return table


@dataclass(frozen=True)
class _Prepared:
    study: Study
    points: list
    definition: dict
    prepared: tuple  # (SystemSpec, Scenario, Simulator) of the pilot
    seconds: float   # the pilot run's wall time


def _prepare(system, scenario, grid, sample, samples, design, seed, metrics, gradients, sets,
             t_end, rtol):
    """Everything checked before a run is made: the system, the settings, the design points
    and, by a pilot run, the metrics."""
    from ..simulate import Simulator
    spec, sc, text = _system(system, scenario)
    if t_end is None and spec.needs_t_end:
        raise GearlibError(f"{spec.name}: a model file has no scenario that sets the end of the "
                           f"run; give --t-end S (t_end= in Python)")
    if t_end is not None and not 0 < t_end < 1e9:
        raise GearlibError(f"--t-end {t_end:g}: give the end of the run in seconds, > 0")
    options = _options(spec, rtol)
    sim = Simulator(spec.build(), **options)
    unit_of = _unit_of(spec, sim.flat)
    fixed = _fixed_sets(sim.flat, sets, unit_of)
    axes = [g if isinstance(g, designs.Axis) else designs.parse_grid(g, unit_of) for g in grid]
    dists = [s if isinstance(s, designs.Distribution) else designs.parse_sample(s, unit_of)
             for s in sample]
    pts = designs.points(axes, dists, samples, design, seed)
    clash = sorted(set(fixed) & set(pts[0]))
    if clash:
        raise GearlibError(f"{', '.join(clash)}: both set (--set) and swept; give it once")
    wanted, seconds = _pilot(spec, sc, sim, fixed, t_end, metrics)
    study = Study(text, sc.name, fixed, t_end, options, tuple(wanted), tuple(pts[0]), gradients,
                  _version(text))
    return _Prepared(study, pts, _definition(study, axes, dists, samples, design, seed),
                     (spec, sc, sim), seconds)


def _system(system, scenario):
    from ..cli.common import system as find
    text = system
    if ".py" in system:  # a model file: the workers import it by its absolute path
        path, sep, func = system.rpartition(":") if ".py:" in system else (system, "", "")
        text = os.path.abspath(path) + sep + func
    spec = find(text)
    return spec, spec.scenario(scenario), text


def _version(text):
    """A hash of a model file's text (empty for a registered system)."""
    import hashlib
    path = text.rpartition(":")[0] if ".py:" in text else ""
    if not (path and os.path.isfile(path)):
        return ""
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()[:16]


def _options(spec, rtol):
    opts = dict(spec.simulator_options)
    if rtol is not None:
        if not 1e-14 <= rtol <= 1e-2:
            raise GearlibError(f"rtol {rtol:g}: give a relative tolerance between 1e-14 and 1e-2")
        opts.update(rtol=rtol, atol=rtol * 1e-2)
    return opts


def _unit_of(spec, flat):
    """The declared unit of a parameter a sweep may vary; raises naming why it cannot."""
    import fnmatch

    def unit_of(name):
        if name not in flat.param_index:
            if any(b[0] == name for b in flat.bound):
                raise GearlibError(f"{name}: computed from other parameters; sweep the ones it "
                                   f"depends on")
            raise GearlibError(f"{name}: not a parameter of {spec.name}"
                               + did_you_mean(name, flat.param_index)
                               + f" (gearlib params {spec.name} lists them)")
        why = next((r for pat, r in spec.fixed.items() if fnmatch.fnmatchcase(name, pat)), None)
        why = why or flat.unused_reason(name)
        if why:
            raise GearlibError(f"{name}: a run cannot change it: {why}")
        _, _, _, par = flat.free[flat.param_index[name]]
        return par.spec.unit
    return unit_of


def _fixed_sets(flat, sets, unit_of):
    from ..settings import parse_sets
    fixed = dict(sets) if isinstance(sets, dict) else parse_sets(sets, flat)
    for name in fixed:
        unit_of(name)
    flat.parameter_values(fixed)
    return fixed


def _pilot(spec, sc, sim, fixed, t_end, metrics):
    """One run at the fixed settings: it checks the metrics on a real result and measures
    what a run costs. Returns (metrics, seconds)."""
    t0 = time.perf_counter()
    extra = {} if t_end is None else {"t_end": t_end}
    try:
        res = sc.run(sim, dict(fixed), **extra)
    except GearlibError as exc:
        raise GearlibError(f"the sweep's nominal run (its --set values, no inputs varied) "
                           f"fails, so its metrics cannot be checked: {exc}") from None
    seconds = time.perf_counter() - t0
    wanted = resolve(metrics, spec, res.t_end)
    try:
        values(wanted, res, spec, sc.name)
    except (GearlibError, KeyError) as exc:
        raise GearlibError(f"--metric: {exc.args[0] if exc.args else exc}") from None
    return wanted, seconds


def _definition(study, axes, dists, samples, design, seed):
    """What makes two sweeps the same (for ``resume``), as JSON-able values."""
    return {"system": study.system, "model_file_version": study.version,
            "scenario": study.scenario, "sets": study.sets,
            "t_end": study.t_end, "rtol": study.options.get("rtol"),
            "grid": [[a.name, a.start, a.stop, a.n] for a in axes],
            "sample": [[s.name, s.kind, list(s.args)] for s in dists],
            "samples": samples, "design": design if dists else None, "seed": seed,
            "metrics": [w.name for w in study.wanted], "gradients": study.gradients}


def _failed(store, done):
    if store is None or not done:
        return 0
    return int((store.table()["status"] != "ok").sum())


def _table(store, kept):
    import pandas as pd
    if store is not None:
        return store.table()
    df = pd.DataFrame(kept)
    return df.sort_values("run", kind="stable").reset_index(drop=True) if len(df) else df


class _Collector:
    """Rows as they arrive: kept (in the store every :data:`FLUSH_SECONDS`, else in memory)
    and counted by the progress line; ``callback(progress)`` after every batch."""

    def __init__(self, store, prog, callback):
        self.store, self.prog, self.callback = store, prog, callback
        self.kept, self.buffer, self.last = [], [], time.perf_counter()

    def add(self, rows):
        self.buffer += rows
        if self.store is None:
            self.kept += rows
        if time.perf_counter() - self.last >= FLUSH_SECONDS:
            self.flush()
        self.prog.update(rows)
        if callable(self.callback):
            self.callback(self.prog)
        check_stop()

    def flush(self):
        if self.store is not None and self.buffer:
            self.store.add(self.buffer)
        self.buffer, self.last = [], time.perf_counter()

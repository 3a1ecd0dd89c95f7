"""One sweep's runs, as the workers make them: the :class:`Study` (what every run shares, small
and picklable) and :func:`run_batch` (a list of design points -> a list of table rows).

A worker builds the system, reduces its modes and makes its Simulator once per study (the
module-level cache, :func:`cache_key`) and reuses them for every run it is given.
A run that fails, for any reason, is a row with ``status`` "failed" and its error; it never
stops the batch.
"""
from __future__ import annotations

import math
import os
import socket
import time
from dataclasses import dataclass

from ..errors import GearlibError

#: the columns of every row after its inputs, metrics and gradients
STATUS_COLUMNS = ("status", "error", "wall_s", "worker")


@dataclass(frozen=True)
class Study:
    """What every run of a sweep shares.

    ``system``: a registered name or a model file ``/abs/path.py:FUNCTION`` (the workers import
    it); ``scenario``; ``sets``: fixed parameter values {name: value} (declared units);
    ``t_end`` [s] or None for the scenario's; ``options``: Simulator options; ``wanted``: the
    metrics (:class:`gearlib.sweeps.metrics.Wanted`); ``inputs``: the names the design varies;
    ``gradients``: exact derivatives of the functional metrics w.r.t. the inputs; ``version``:
    a hash of the model file's text (so that a worker does not reuse a model built from another
    version of the file, and a sweep is not resumed on another).
    """
    system: str
    scenario: str
    sets: dict
    t_end: float
    options: dict
    wanted: tuple
    inputs: tuple
    gradients: bool = False
    version: str = ""


_PREPARED: dict = {}


def cache_key(study):
    """What a built system depends on: the system (and its file's version), the scenario and
    the Simulator options; sweeps that share it share a worker's built system."""
    return (study.system, study.version, study.scenario, tuple(sorted(study.options.items())))


def prepared(study):
    """``(SystemSpec, Scenario, Simulator)`` of ``study``, built once per process."""
    key = cache_key(study)
    hit = _PREPARED.get(key)
    if hit is None:
        from ..cli.common import system
        from ..simulate import Simulator
        spec = system(study.system)
        sc = spec.scenario(study.scenario)
        hit = (spec, sc, Simulator(spec.build(), **study.options))
        _PREPARED.clear()
        _PREPARED[key] = hit
    return hit


def run_batch(study, batch):
    """Rows for the design points ``batch`` (a list of ``(run, {name: value})``)."""
    return [run_point(study, run, point) for run, point in batch]


def empty_row(study, run, point):
    """A row of the table before its run: ``run``, the inputs, status, error, wall time,
    worker, then the metrics and their gradients as NaN."""
    from .metrics import gradient_columns
    row = {"run": int(run), **point}
    row.update({w.name: math.nan for w in study.wanted})
    if study.gradients:
        row.update({c: math.nan for c in gradient_columns(study.wanted, study.inputs)})
    row.update(status="ok", error="", wall_s=math.nan,
               worker=f"{socket.gethostname()}:{os.getpid()}")
    return row


def run_point(study, run, point):
    """The table row of one design point (:func:`empty_row`, filled by its run)."""
    row = empty_row(study, run, point)
    t0 = time.perf_counter()
    try:
        prepared(study)  # (once per process: not part of the run's wall time)
        t0 = time.perf_counter()
        row.update(measure(study, point))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row with its error
        row["status"] = "failed"
        row["error"] = error_text(exc)
    row["wall_s"] = time.perf_counter() - t0
    return row


def measure(study, point):
    """``{column: value}`` of the metrics (and gradients) of the run at ``point``."""
    from .metrics import values
    spec, sc, sim = prepared(study)
    params = {**study.sets, **point}  # (the run checks their names and values)
    extra = {} if study.t_end is None else {"t_end": study.t_end}
    res = sc.run(sim, params, tape=study.gradients, **extra)
    out = values(study.wanted, res, spec, sc.name)
    if study.gradients:
        occur = [w for w in study.wanted if w.functional is not None and not math.isnan(out[w.name])]
        out.update(gradients(study, sim, sc, res, occur))
    return out


def gradients(study, sim, sc, res, wanted):
    """The values and exact gradients w.r.t. the inputs of the functional metrics ``wanted``
    (those that occur in the run; forward mode: one tangent per input)."""
    funcs = [w.functional for w in wanted]
    if not funcs:
        return {}
    if sc.derivatives is None:
        raise GearlibError(f"scenario {sc.name!r} has no derivatives; run without --gradients")
    d = sc.derivatives(sim, res, funcs, list(study.inputs), "forward")
    out = {}
    for w in wanted:
        r = d[w.functional.name]
        out[w.name] = float(r["value"])
        out.update({f"d({w.name})/d({x})": float(r["d"][x]) for x in study.inputs})
    return out


def error_text(exc):
    """One line for the table: gearlib's own message, or the type and message of another."""
    text = str(exc).strip().splitlines()
    first = " ".join(s.strip() for s in text) if text else ""
    if isinstance(exc, GearlibError):
        return f"{type(exc).__name__}: {first}"
    return f"{type(exc).__name__} (not a gearlib error; please report it): {first}"

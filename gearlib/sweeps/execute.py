"""Where a sweep's runs are made: in this process, or on Dask distributed (a ``LocalCluster``
of worker processes, or an existing cluster by its scheduler's address).

The design points go out in batches (:func:`batch_size`), one task each; the workers keep the
built system between tasks (:mod:`.study`). Dask reschedules the tasks of a worker that dies;
a batch whose workers died ``distributed.scheduler.allowed-failures`` times is split into
single runs, and a single run that kills its worker that often is a failed row.
"""
from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import signal
import threading

from ..errors import GearlibError
from .study import empty_row, run_batch

#: the work a task should carry at least [s], so that Dask's per-task cost (a few ms) stays
#: under 5 % of it
TASK_SECONDS = 0.25
#: tasks per worker at least, so that the last tasks do not leave workers idle for long
TASKS_PER_WORKER = 4


@contextlib.contextmanager
def stop_on_signals():
    """While the sweep runs, Ctrl-C (SIGINT) and ``kill`` (SIGTERM) ask it to stop after the
    batch in hand (:func:`check_stop` raises KeyboardInterrupt then, once the rows that arrived
    are kept); a second Ctrl-C stops at once. Outside the main thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    asked = []

    def ask(signum, frame):
        if asked and signum == signal.SIGINT:
            raise KeyboardInterrupt
        asked.append(signum)
    before = {s: signal.signal(s, ask) for s in (signal.SIGINT, signal.SIGTERM)}
    _STOP.append(asked)
    try:
        yield
    finally:
        _STOP.remove(asked)
        for s, h in before.items():
            signal.signal(s, h)


_STOP: list = []


def check_stop():
    """Raise KeyboardInterrupt if a signal asked the sweep to stop (:func:`stop_on_signals`)."""
    if _STOP and _STOP[-1]:
        raise KeyboardInterrupt


def batch_size(n_runs, n_workers, run_seconds):
    """Runs per task: enough for :data:`TASK_SECONDS` of work, few enough for
    :data:`TASKS_PER_WORKER` tasks per worker."""
    by_cost = math.ceil(TASK_SECONDS / max(run_seconds, 1e-6))
    by_balance = math.ceil(n_runs / (max(n_workers, 1) * TASKS_PER_WORKER))
    return max(1, min(by_cost, by_balance))


def run_serial(study, batches, on_rows):
    """Run the batches here, one after another."""
    for b in batches:
        on_rows(run_batch(study, b))


@contextlib.contextmanager
def executor(workers=None, scheduler=None):
    """``(run, n_workers)``, ``run(study, batches, on_rows)``: in this process for ``workers=0``
    without a scheduler, else on the Dask cluster of :func:`client` (``n_workers``: its
    workers when the sweep starts)."""
    if workers == 0 and not scheduler:
        yield run_serial, 1
        return
    with client(workers, scheduler) as c:
        n = len(c.scheduler_info().get("workers", {})) or workers or os.cpu_count() or 1
        yield functools.partial(run_dask, c), n


@contextlib.contextmanager
def client(workers=None, scheduler=None):
    """A Dask client: ``scheduler`` itself if it is a ``distributed.Client`` (kept open), a new
    one of the cluster at the address ``scheduler``, or of a new ``LocalCluster`` of
    ``workers`` single-threaded processes (default: one per core), closed afterwards."""
    from distributed import Client, LocalCluster
    if isinstance(scheduler, Client):
        yield scheduler
        return
    if scheduler:
        try:
            c = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise GearlibError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                               f"({exc}); start one (dask scheduler) or leave --scheduler "
                               f"out for a local cluster") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or os.cpu_count() or 1
    try:
        # (":0": the scheduler's HTTP server on a free port, beside any other local cluster)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
    except RuntimeError as exc:
        raise GearlibError(f"the local Dask cluster's {n} worker processes did not start "
                           f"({exc}): each starts by importing the main script; from a script, "
                           f"call gearlib.sweep under 'if __name__ == \"__main__\":' and run "
                           f"it from a file (not from standard input), or give workers=0 "
                           f"(--workers 0) to run here") from None
    with cluster, Client(cluster) as c:
        yield c


def run_dask(c, study, batches, on_rows, task=run_batch):
    """Run the batches on the cluster of the client ``c`` (``task(study, batch) -> rows``),
    calling ``on_rows`` as each finishes (in the order they finish)."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker
    pending = {c.submit(task, study, b, pure=False): b for b in batches}
    done = as_completed(list(pending))
    for fut in done:
        b = pending.pop(fut)
        try:
            rows = fut.result()
        except KilledWorker as exc:
            if len(b) > 1:  # find the run that kills its worker: one task per run
                for point in b:
                    f = c.submit(task, study, [point], pure=False)
                    pending[f] = [point]
                    done.add(f)
                continue
            rows = [_killed_row(study, b[0], exc)]
        on_rows(rows)


def _killed_row(study, point, exc):
    row = empty_row(study, *point)
    row.update(status="failed", error=f"KilledWorker: the worker process making this run died "
                                      f"each time it was tried (out of memory, or a crash in "
                                      f"compiled code): {exc}")
    return row

"""Compiled integrators kept on disk, between runs and processes.

CasADi's JIT compiles a mode's integrator functions with a C compiler: 1.5x faster integration,
at about half a second of gcc per integrator. The cache keeps each compiled integrator, with its
machine code embedded (``jit_serialize='embed'``), under a key that covers everything it is
built from: the mode's DAE Function (:mod:`gearlib.idas`), the number of samples, the IDAS
options, the compiler and the versions of gearlib and CasADi. The engine's other functions of
a mode (its invariants, outputs, energy audit: SX Functions evaluated over many samples at a
time) are compiled and cached alike, keyed by the Function itself.

The simulator's ``jit`` setting (default: the environment's ``GEARLIB_JIT``, else ``auto``):

- ``auto``: a cached integrator is loaded; one not yet cached is built for CasADi's virtual
  machine, so the run goes on at once, and queued for a background worker process that
  compiles it once the process that queued it has ended (so that it never competes with a run),
  for the processes after it. Without a C compiler or a writable cache, ``auto`` integrates on
  the virtual machine.
- ``on`` (``True``): compiled before the run where not cached (needs a C compiler).
- ``off`` (``False``): the virtual machine only.

Compiled code and the virtual machine give the same results to the bit (gcc ``-O2`` without
fast-math and without contraction into fused multiply-adds), so whether the cache was warm
does not change a result. The cache lives in ``GEARLIB_CACHE_DIR``, else
``$XDG_CACHE_HOME/gearlib`` or ``~/.cache/gearlib``; deleting it is always safe.
:func:`work` is the worker: it compiles every queued integrator in ``DIR/pending`` and exits.
"""
from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import casadi as ca

from . import idas
from .errors import ModelError

#: the C compiler's options: no reassociation and no fused multiply-adds, so that compiled
#: code computes what the virtual machine computes
FLAGS = ["-O2", "-ffp-contract=off"]
#: changes whenever what the cache stores changes
FORMAT = 2


def mode(setting=None):
    """``"auto"``, ``"on"`` or ``"off"`` from a ``jit`` argument (None: ``GEARLIB_JIT``)."""
    if setting is None:
        setting = os.environ.get("GEARLIB_JIT", "auto")
    table = {True: "on", False: "off", "on": "on", "off": "off", "auto": "auto",
             "1": "on", "0": "off", "true": "on", "false": "off"}
    key = setting.lower() if isinstance(setting, str) else setting
    if key not in table:
        raise ModelError(f"jit = {setting!r}: use 'auto', 'on' (True) or 'off' (False)")
    return table[key]


def compiler():
    """The C compiler CasADi's shell JIT will call (``CC``, else gcc or cc on PATH), or None."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    return shutil.which("gcc") or shutil.which("cc")


def directory():
    """The cache directory, created if needed, or None where it cannot be written."""
    d = os.environ.get("GEARLIB_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "gearlib")
    d = os.path.abspath(os.path.join(d, f"jit{FORMAT}"))
    try:
        os.makedirs(os.path.join(d, "pending"), exist_ok=True)
    except OSError:
        return None
    return d if os.access(d, os.W_OK) else None


def jit_options(cc):
    """CasADi's options for a compiled Function. CasADi writes the compiler's files (C source,
    object, shared library; also the library of a loaded Function) to the working directory;
    gearlib builds and loads in a scratch folder it removes (:func:`_scratch`), so CasADi's own
    clean-up, which leaves a loaded Function's library behind, is off."""
    return {"jit": True, "compiler": "shell", "jit_serialize": "embed", "jit_cleanup": False,
            "jit_options": {"flags": list(FLAGS), "verbose": False, "compiler": cc,
                            "cleanup": False}}


def key(dae_fn, grid, opts, cc):
    """The cache key of an integrator: a hash of everything it is built from."""
    return _hash(dae_fn, {"kind": "integrator", "grid": int(grid), "opts": opts, "cc": cc})


def function_key(fn, cc):
    """The cache key of a compiled copy of the SX Function ``fn``."""
    return _hash(fn, {"kind": "function", "cc": cc})


def _hash(fn, what):
    from . import __version__
    h = hashlib.sha256()
    h.update(fn.serialize().encode())
    h.update(json.dumps({**what, "flags": FLAGS, "casadi": ca.__version__, "gearlib": __version__,
                         "format": FORMAT, "machine": platform.machine()},
                        sort_keys=True, default=str).encode())
    return h.hexdigest()[:32]


def load(d, k):
    """The cached integrator ``k`` from directory ``d``, or None."""
    path = os.path.join(d, k + ".casadi")
    if not os.path.exists(path):
        return None
    try:
        with open(path) as fh:
            text = fh.read()
        with _scratch():
            return ca.Function.deserialize(text)
    except (OSError, RuntimeError):
        _remove(path)  # unreadable (another version, a truncated write): compiled again
        return None


_scratch_dir = {}


@contextlib.contextmanager
def _scratch():
    """Run in this process's scratch folder: CasADi writes the compiler's files, and the
    library of a loaded Function, to the working directory of the moment, and some of them only
    when the Function is released. The folder (``gearlib-jit-PID-*`` in the system's temporary
    folder) is removed at exit; what a process that ended before could not remove, the next one
    does."""
    pid = os.getpid()
    if pid not in _scratch_dir:
        _sweep_scratch()
        _scratch_dir[pid] = tempfile.mkdtemp(prefix=f"gearlib-jit-{pid}-")
        atexit.register(shutil.rmtree, _scratch_dir[pid], ignore_errors=True)
    here = os.getcwd()
    os.chdir(_scratch_dir[pid])
    try:
        yield
    finally:
        os.chdir(here)


def _sweep_scratch():
    tmp = tempfile.gettempdir()
    for name in os.listdir(tmp):
        parts = name.split("-")
        if len(parts) >= 4 and name.startswith("gearlib-jit-") and parts[2].isdigit() \
                and not _alive(int(parts[2])):
            shutil.rmtree(os.path.join(tmp, name), ignore_errors=True)


def compile_now(d, k, name, dae_fn, grid, opts, cc):
    """Compile and, with a directory ``d``, store the integrator; returns it."""
    with _scratch():
        F = idas.build(name, dae_fn, grid, {**opts, **jit_options(cc)})
        if d is not None:
            _write(os.path.join(d, k + ".casadi"), F.serialize())
    return F


def compile_function(d, k, fn, cc):
    """A compiled copy of the SX Function ``fn`` (stored in ``d`` if given)."""
    ins = fn.sx_in()
    with _scratch():
        F = ca.Function(fn.name(), ins, fn.call(ins), fn.name_in(), fn.name_out(), jit_options(cc))
        if d is not None:
            _write(os.path.join(d, k + ".casadi"), F.serialize())
    return F


def submit(d, k, name, dae_fn, grid, opts, cc):
    """Queue the integrator for the background worker (started if none is running)."""
    _queue(d, k, {"kind": "integrator", "name": name, "dae": dae_fn.serialize(),
                  "grid": int(grid), "opts": opts, "cc": cc})


def submit_function(d, k, fn, cc):
    """Queue a compiled copy of the SX Function ``fn`` for the background worker."""
    _queue(d, k, {"kind": "function", "fn": fn.serialize(), "cc": cc})


def _queue(d, k, spec):
    path = os.path.join(d, "pending", k + ".json")
    if not os.path.exists(path) and not os.path.exists(os.path.join(d, k + ".failed")):
        _write(path, json.dumps({**spec, "pid": os.getpid()}))
    _ensure_worker(d)


def _ensure_worker(d):
    pidfile = os.path.join(d, "worker.pid")
    try:
        with open(pidfile) as fh:
            if _alive(int(fh.read().strip())):
                return  # a worker is running; it picks up what was queued
    except (OSError, ValueError):
        pass
    with open(os.path.join(d, "worker.log"), "ab") as log:
        p = subprocess.Popen([sys.executable, "-c", f"from gearlib.jitcache import work; work({d!r})"],
                             stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                             start_new_session=True, close_fds=True,
                             cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    _write(pidfile, str(p.pid))  # before the worker starts: later submissions see it running


def work(d):
    """The worker: compile every queued integrator once the process that queued it has ended;
    exit when none is left."""
    if hasattr(os, "nice"):
        os.nice(10)
    pidfile = os.path.join(d, "worker.pid")
    _write(pidfile, str(os.getpid()))
    try:
        while True:
            pending = sorted(f for f in os.listdir(os.path.join(d, "pending")) if f.endswith(".json"))
            if not pending:
                return
            specs = [(f, _read_spec(os.path.join(d, "pending", f))) for f in pending]
            ready = [(f, s) for f, s in specs if s is None or not _alive(s.get("pid"))]
            if not ready:
                time.sleep(0.5)
                continue
            for f, spec in ready:
                _compile_spec(d, f[:-5], spec)
                _remove(os.path.join(d, "pending", f))
    finally:
        _remove(pidfile)


def _read_spec(path):
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def _compile_spec(d, k, spec):
    try:
        if spec is None:
            raise ValueError("unreadable queue entry")
        if os.path.exists(os.path.join(d, k + ".casadi")):
            return
        if spec.get("kind") == "function":
            compile_function(d, k, ca.Function.deserialize(spec["fn"]), spec["cc"])
        else:
            compile_now(d, k, spec["name"], ca.Function.deserialize(spec["dae"]), spec["grid"],
                        spec["opts"], spec["cc"])
    except Exception as exc:  # noqa: BLE001 - recorded, never retried in a loop
        _write(os.path.join(d, k + ".failed"), f"{type(exc).__name__}: {exc}\n")


def _alive(pid):
    if not pid or pid == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError):
        return False
    try:  # a child that has ended but was not reaped yet counts as ended
        with open(f"/proc/{int(pid)}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


def _write(path, text):
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _remove(path):
    try:
        os.remove(path)
    except OSError:
        pass


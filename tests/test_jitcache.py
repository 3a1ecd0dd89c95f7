"""Compiled integrators and their on-disk cache (gearlib/jitcache.py).

- ``jit='auto'``: a run with a cold cache integrates on CasADi's virtual machine at once and
  queues its integrators for the background worker; the next simulator loads them compiled, and
  both give the same results to the bit;
- ``jit='on'`` compiles before the run and stores what it compiled;
- a damaged cache entry is compiled again; a missing compiler or a bad setting is a clear error.
"""
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

import gearlib
from gearlib import jitcache
from gearlib.errors import ModelError

from test_friction import two_inertias


@pytest.fixture
def cache(tmp_path, monkeypatch):
    if jitcache.compiler() is None:
        pytest.skip("no C compiler on this machine: compiled integrators cannot be tested")
    monkeypatch.setenv("GEARLIB_CACHE_DIR", str(tmp_path / "cache"))
    return os.path.join(str(tmp_path / "cache"), f"jit{jitcache.FORMAT}")


def _wait_for_worker(d, n, timeout=180.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        done = [f for f in os.listdir(d) if f.endswith(".casadi")]
        if len(done) >= n and not os.path.exists(os.path.join(d, "worker.pid")):
            return
        time.sleep(0.2)
    failed = [open(os.path.join(d, f)).read() for f in os.listdir(d) if f.endswith(".failed")]
    log = open(os.path.join(d, "worker.log")).read() if os.path.exists(os.path.join(d, "worker.log")) else ""
    raise AssertionError(f"the worker compiled {len(done)} of {n} integrators in {timeout} s; "
                         f"failures {failed}; log {log[-2000:]}")


def _same(a, b):
    assert [(e.time, e.component, e.to_mode) for e in a.events] == \
        [(e.time, e.component, e.to_mode) for e in b.events]
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.values(), b.values())


_FIRST = """
import json, gearlib
from test_friction import two_inertias
sim = gearlib.Simulator(two_inertias(), jit="auto", energy=True)
sim.run(3.0)
print(json.dumps(dict(sim.stats)))
"""


def test_auto_runs_at_once_and_the_next_process_loads_the_compiled_integrators(cache):
    """The first process runs on the virtual machine and queues its integrators; the worker
    compiles them after it has ended; a later simulator loads them, with the same results."""
    env = dict(os.environ, GEARLIB_JIT="auto",
               PYTHONPATH=os.pathsep.join([os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")]))
    p = subprocess.run([sys.executable, "-c", _FIRST], capture_output=True, text=True, env=env,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    stats = json.loads(p.stdout.strip().splitlines()[-1])
    queued = stats["integrators_jit_queued"]
    assert queued == stats["integrators_built"] >= 2  # sliding, then stuck
    assert stats["functions_jit_queued"] >= 2  # invariants, outputs ... of each mode
    assert stats.get("integrators_jit_cached", 0) == stats.get("functions_jit_cached", 0) == 0
    _wait_for_worker(cache, queued + stats["functions_jit_queued"])
    vm = gearlib.Simulator(two_inertias(), jit="off", energy=True).run(3.0)
    again = gearlib.Simulator(two_inertias(), jit="auto", energy=True)
    compiled = again.run(3.0)
    assert again.stats["integrators_jit_cached"] == again.stats["integrators_built"] == queued
    assert again.stats["functions_jit_cached"] == stats["functions_jit_queued"]
    assert again.stats["integrators_jit_queued"] == again.stats["functions_jit_queued"] == 0
    _same(vm, compiled)
    # another model structure (a different inertia is a parameter, not structure: same key)
    other = gearlib.Simulator(two_inertias(J2=3.0), jit="auto", energy=True)
    other.run(3.0)
    assert other.stats["integrators_jit_cached"] == queued


def test_on_compiles_before_the_run_and_stores_it(cache, tmp_path, monkeypatch):
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    sim = gearlib.Simulator(two_inertias(), jit=True)
    a = sim.run(3.0)
    b = gearlib.Simulator(two_inertias(), jit="off").run(3.0)
    _same(a, b)  # reading every value compiles the last functions the results evaluate lazily
    n = sim.stats["integrators_jit_compiled"]
    assert n == sim.stats["integrators_built"] >= 2
    nf = sim.stats["functions_jit_compiled"]
    assert len([f for f in os.listdir(cache) if f.endswith(".casadi")]) == n + nf
    again = gearlib.Simulator(two_inertias(), jit="on")
    _same(a, again.run(3.0))
    assert again.stats["integrators_jit_cached"] == n and again.stats["integrators_jit_compiled"] == 0
    assert again.stats["functions_jit_cached"] == nf and again.stats["functions_jit_compiled"] == 0
    # the compiler's intermediate files (C source, object, shared library of compiled and of
    # loaded functions) go to the temporary folder, never the working directory
    assert os.listdir(tmp_path / "work") == []


def test_a_damaged_cache_entry_is_compiled_again(cache):
    gearlib.Simulator(two_inertias(), jit=True).run(3.0)
    files = [f for f in os.listdir(cache) if f.endswith(".casadi")]
    with open(os.path.join(cache, files[0]), "w") as fh:
        fh.write("not a serialized function")
    sim = gearlib.Simulator(two_inertias(), jit=True)
    sim.run(3.0)
    compiled = sim.stats["integrators_jit_compiled"] + sim.stats["functions_jit_compiled"]
    cached = sim.stats["integrators_jit_cached"] + sim.stats["functions_jit_cached"]
    assert compiled == 1 and cached == len(files) - 1


def test_jit_settings_are_checked(monkeypatch):
    with pytest.raises(ModelError, match=r"jit = 'fast': use 'auto', 'on' \(True\) or 'off' \(False\)"):
        gearlib.Simulator(two_inertias(), jit="fast")
    monkeypatch.setattr(jitcache, "compiler", lambda: None)
    with pytest.raises(ModelError, match=r"jit='on' compiles with a C compiler, and none was found"):
        gearlib.Simulator(two_inertias(), jit=True)
    assert gearlib.Simulator(two_inertias(), jit="auto").jit == "off"
    monkeypatch.setenv("GEARLIB_JIT", "off")
    assert gearlib.Simulator(two_inertias()).jit == "off"

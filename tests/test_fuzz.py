"""Property-based fuzzing of random drivetrains (issue 8).

Random valid drivetrains are chains and trees of inertias joined by spring-dampers, dampers,
ideal gears and clutches, with brakes, torque drives, PI speed drives and compliant grounds on the
nodes; parameters span several orders of magnitude, normal forces follow steps, ramps, tables,
sines or constants. Properties:

- the run finishes, within a wall-clock budget per case (never a hang, never a crash, never
  NaN/inf in the results); a valid drivetrain may end only in a SimulationError (its integration
  failed, or its event budget ran out), and at least MIN_COMPLETE of a property's examples must
  run to the end;
- energy balance: stored - stored(0) - supplied + dissipated = 0 to 1e-6 of the throughput;
- a stuck clutch or brake never transmits more than its static capacity ``tau0_max``, a sliding
  one always opposes its slip (``tau * w_rel >= 0``), a free one transmits nothing, and the
  dissipated energy never decreases (all up to the event tolerance the simulator declares);
- angular momentum ``sum J w`` is conserved where no external torque acts (free trees of
  inertias, springs, dampers and clutches);
- the same model built twice gives identical results, and so does a second run of one simulator;
- malformed variants (a signal input cut, a flange connected to a signal, an inertia's flanges
  joined) always raise the right gearlib error when built; a spring or a damper shorted runs
  with the properties above, unless the rigid join contradicts fixed start speeds, and then it
  raises that error (:func:`short_conflict` says which); a flange connection cut runs with the
  properties above where it leaves a shaft, gear, brake or ground dangling, raises a
  StructureError where it leaves a torque source or a speed sensor open, and may do either at a
  clutch (:func:`cut_target`); a doubled flange or signal connection changes nothing at all
  (the same outcome, bit-identical results).

Each test tallies its examples (:class:`Tally`): how they ended, whether they switched modes,
which branches of the generator they took; after the last one it checks the shares above and
that every branch of the generator was drawn. Explicit examples (``COVER``, ``FREE_COVER``)
take every branch whatever hypothesis draws, and each mutation variant is a test of its own.

Every case runs in a worker process (this file run as a script) so that a hang in compiled code
can be stopped: a case over its budget (``GEARLIB_FUZZ_BUDGET`` seconds, default 60) is a failure
and the worker is replaced. Profiles (tests/conftest.py): the default "ci" profile runs
derandomized examples (50, scaled per property by its cost: see the settings below);
``GEARLIB_FUZZ=long`` runs many random ones (``GEARLIB_FUZZ_EXAMPLES``, scaled alike). Cases
found failing are kept below as regular regression tests.
"""
from __future__ import annotations

import json
import math
import os
import select
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter

# ---- model builder (used by the worker; plain data in, model out) -----------------------------


def _signal(m, name, s):
    """A signal block from a schedule spec, added to ``m`` as ``name``; returns its output."""
    from gearlib.components.blocks import Constant, Ramp, Sine, Step, TimeTable
    kind = s["kind"]
    if kind == "const":
        blk = Constant(k=s["k"])
    elif kind == "step":
        blk = Step(offset=s["offset"], height=s["height"], start_time=s["start"])
    elif kind == "ramp":
        blk = Ramp(offset=s["offset"], height=s["height"], start_time=s["start"],
                   duration=s["duration"])
    elif kind == "table":
        blk = TimeTable(times=s["times"], values=s["values"])
    elif kind == "sine":
        blk = Sine(offset=s["offset"], amplitude=s["amplitude"], f=s["f"], phase=s["phase"])
    else:
        raise ValueError(kind)
    m.add(name, blk)
    return blk.y


def _friction(cls, f):
    kw = dict(mu_k=f["mu_k"], w_stb=f["w_stb"], delta=f["delta"], peak=f["peak"],
              cgeo=f["cgeo"], fn_max=f["fn_max"])
    if f.get("mu_s") is not None:
        kw["mu_s"] = f["mu_s"]
    return cls(**kw)


def build(spec, mutation=None):
    """The model described by ``spec`` (see :func:`drivetrains`) and a description of it.

    ``mutation`` (optional): ``{"drop": k}`` leaves out the k-th connection, ``{"double": k}``
    makes it twice, ``{"wrong_domain": i}`` connects node i's flange to a signal output,
    ``{"join_inertia": i}`` joins node i's two flanges, ``{"short_edge": k}`` rigidly joins the
    two ends of the k-th edge (it must be a spring/damper edge)."""
    from gearlib import Model
    from gearlib.components.blocks import PID, Constant
    from gearlib.components.friction import Brake, Clutch
    from gearlib.components.rotational import (Damper, Fixed, IdealGear, Inertia, SpeedSensor,
                                               SpringDamper, Torque)
    mutation = mutation or {}
    m = Model("fuzz")
    conns = []  # (a, b, is_signal)

    def conn(a, b, signal=False):
        conns.append((a, b, signal))

    nodes = []
    for i, n in enumerate(spec["nodes"]):
        nodes.append(m.add(f"J{i}", Inertia(J=n["J"], phi0=0.0 if n["w0"] is not None else None,
                                           w0=n["w0"])))
    friction = []
    for k, e in enumerate(spec["edges"]):
        a, b = nodes[e["a"]], nodes[e["b"]]
        if e["kind"] == "spring":
            # d may be 0: an undamped SpringDamper (reduced like a Spring where an end is free)
            el = m.add(f"e{k}", SpringDamper(c=e["c"], d=e["d"]))
        elif e["kind"] == "damper":
            el = m.add(f"e{k}", Damper(d=e["d"]))
        elif e["kind"] == "gear":
            el = m.add(f"e{k}", IdealGear(ratio=e["ratio"]))
        elif e["kind"] == "clutch":
            el = m.add(f"e{k}", _friction(Clutch, e["fric"]))
            conn(_signal(m, f"fn{k}", e["fn"]), el.f_normalized, True)
            friction.append(f"e{k}")
        else:
            raise ValueError(e["kind"])
        conn(a.flange_b, el.flange_a)
        conn(el.flange_b, b.flange_a)
    for k, br in enumerate(spec.get("brakes", [])):
        el = m.add(f"brake{k}", _friction(Brake, br["fric"]))
        conn(nodes[br["node"]].flange_b, el.flange_a)
        conn(_signal(m, f"bfn{k}", br["fn"]), el.f_normalized, True)
        friction.append(f"brake{k}")
    for k, g in enumerate(spec.get("grounds", [])):
        sd = m.add(f"ground_sd{k}", SpringDamper(c=g["c"], d=g["d"]))
        fx = m.add(f"ground{k}", Fixed())
        conn(nodes[g["node"]].flange_a, sd.flange_a)
        conn(sd.flange_b, fx.flange)
    for k, d in enumerate(spec.get("drives", [])):
        tq = m.add(f"drive{k}", Torque())
        conn(tq.flange, nodes[d["node"]].flange_a)
        if d["kind"] == "torque":
            conn(_signal(m, f"dsig{k}", d["signal"]), tq.tau, True)
        else:  # PI speed control of the node
            sens = m.add(f"dspeed{k}", SpeedSensor())
            pid = m.add(f"dpid{k}", PID(kp=d["kp"], kI=d["kI"]))
            conn(nodes[d["node"]].flange_b, sens.flange)
            conn(_signal(m, f"dset{k}", d["setpoint"]), pid.u_s, True)
            conn(sens.w, pid.u_m, True)
            conn(pid.y, tq.tau, True)
    if "short_edge" in mutation:
        e = spec["edges"][mutation["short_edge"]]
        conn(nodes[e["a"]].flange_b, nodes[e["b"]].flange_a)
    if "join_inertia" in mutation:
        i = mutation["join_inertia"]
        conn(nodes[i].flange_a, nodes[i].flange_b)
    for k, (a, b, _) in enumerate(conns):
        if mutation.get("drop") == k:
            continue
        m.connect(a, b)
        if mutation.get("double") == k:
            m.connect(a, b)
    if "wrong_domain" in mutation:
        m.add("stray", Constant(k=1.0))
        m.connect(nodes[mutation["wrong_domain"]].flange_a, m.stray.y)
    info = {"friction": friction, "nodes": [f"J{i}" for i in range(len(nodes))],
            "J": [n["J"] for n in spec["nodes"]], "connections": [s for _, _, s in conns],
            "ends": [(a.owner.name, b.owner.name) for a, b, signal in conns if not signal]}
    return m, info


# ---- tasks run in the worker --------------------------------------------------------------------
SIM = dict(rtol=1e-10, atol=1e-12, energy=True, max_events=3000)
FLOOR_ATOL = 100.0  # slack of the energy integrals, in IDAS tolerances (global against local error)
# the comparisons of two runs (built twice, run twice, a doubled connection) are exact, whatever
# the accuracy: they run at ordinary tolerances (the physics checks need the tight ones above)
SIM_EXACT = dict(rtol=1e-7, atol=1e-9)


def _simulate(spec, mutation=None, **extra):
    import gearlib
    model, info = build(spec, mutation)
    sim = gearlib.Simulator(model, dt=spec["t_end"] / 200, **{**SIM, **extra})
    return sim, sim.run(spec["t_end"]), info


def _outcome(fn):
    """Run ``fn``; a gearlib error becomes a result, anything else propagates (a crash)."""
    import gearlib
    try:
        return fn()
    except gearlib.GearlibError as exc:
        return {"status": "error", "cls": type(exc).__name__, "msg": str(exc)[:2000],
                "partial": _partial(exc)}


def _partial(exc):
    res = getattr(exc, "result", None)
    if res is None:
        return None
    import numpy as np
    return {"finite": bool(np.all(np.isfinite(res.values()))), "t_end": float(res.t_end),
            "complete": bool(res.complete)}


def check_properties(sim, res, info, spec):
    """Measured property violations of one complete run (dict of numbers and flags)."""
    import numpy as np
    from gearlib.components.friction import BACKWARD, FORWARD, FREE, STUCK
    out = {"status": "ok", "events": len(res.events), "samples": len(res.time)}
    vals = [res.values()] + [res[n] for n in ("energy.stored", "energy.supplied", "energy.dissipated")]
    out["finite"] = bool(all(np.all(np.isfinite(v)) for v in vals)) and bool(np.all(np.isfinite(res.time)))
    dt = np.diff(res.time)
    out["time_reversal"] = float(max(0.0, -np.min(dt))) if len(dt) else 0.0
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    throughput = float(np.max(np.abs(E)) + np.max(np.abs(S)) + np.max(np.abs(D)))
    out["energy_throughput"] = throughput
    out["energy_error"] = float(np.max(np.abs(E - E[0] - S + D)) / throughput) if throughput > 0 else 0.0
    # the energy integrals are IDAS states with absolute tolerance atol [J] (nominal 1 J): a
    # run whose throughput is tiny (a model nearly at rest) cannot close its balance better
    # than a few atol, whatever its relative error; FLOOR_ATOL of them are allowed on top
    out["energy_floor"] = FLOOR_ATOL * sim.atol / throughput if throughput > 0 else 0.0
    # D may step back by the integrator's error on it (global error: up to ~100 of its local
    # tolerance rtol |D| + atol; found at 4.9 with a stiff undamped spring), not more; measured
    # in those units
    out["dissipation_decrease"] = (float(max(0.0, -np.min(np.diff(D))))
                                   / (sim.rtol * float(np.max(np.abs(D))) + sim.atol)) if len(D) > 1 else 0.0
    tol = sim.event_tol
    worst = {"stuck_excess": -math.inf, "sliding_push": -math.inf, "free_torque": 0.0}
    torque_scale = max([float(np.max(np.abs(res[n]))) for n in res.signals()
                        if res.unit(n) == "N.m" and len(res[n])] or [0.0])
    for name in info["friction"]:
        comp = sim.flat.model[name]
        ms = comp.modes()
        tnom = ms.modes[STUCK].invariants[0].nominal
        wnom = ms.modes[FORWARD].invariants[0].nominal
        fnom = ms.modes[FORWARD].invariants[1].nominal
        P = comp._params
        mu_max = max(P["mu_k"].value, P["mu_s"].value or 0.0, P["mu_k"].value * P["peak"].value)
        tau_bound = fnom * P["cgeo"].value * mu_max  # largest torque a normal force fnom gives
        mode = res[f"{name}.mode"]
        tau, w, fn = res[f"{name}.tau"], res[f"{name}.w_rel"], res[f"{name}.fn"]
        # static capacity from the parameters (not the model's own tau0_max variable); the
        # reduced equations evaluate it among the model's other torques, so its rounding is
        # that of the largest torque in the model (a 17 N m drive gave ulp(8) = 1.8e-15 N m on a
        # 1.5e-3 N m capacity), not of the capacity itself
        mu0 = P["mu_s"].value if P["mu_s"].value is not None else P["mu_k"].value
        cap = P["peak"].value * mu0 * P["cgeo"].value * fn
        out["capacity_mismatch"] = max(out.get("capacity_mismatch", 0.0), float(
            np.max(np.abs(cap - res[f"{name}.tau0_max"])) / max(tnom, torque_scale)))
        st = mode == STUCK
        if np.any(st):
            # invariants are located within 3 tolerances of the boundary (gearlib.simulate)
            excess = (np.abs(tau[st]) - cap[st] - 3 * tol * tnom) / tnom
            worst["stuck_excess"] = max(worst["stuck_excess"], float(np.max(excess)))
        sl = (mode == FORWARD) | (mode == BACKWARD)
        if np.any(sl):
            # w_rel has the sign of the mode and fn >= 0, each within 3 tolerances
            sign = np.where(mode[sl] == FORWARD, 1.0, -1.0)
            slack = 3 * tol * (wnom * np.abs(tau[sl]) + np.abs(w[sl]) * tau_bound)
            push = -(tau[sl] * w[sl] + slack) / (tnom * wnom)
            worst["sliding_push"] = max(worst["sliding_push"], float(np.max(push)))
            wrong = -(sign * tau[sl]) - 3 * tol * tau_bound  # the torque has the mode's sign
            worst["sliding_push"] = max(worst["sliding_push"], float(np.max(wrong)) / tnom)
        # a lock needs zero slip: the slip just before each switch into STUCK, in event
        # tolerances of the slip-speed nominal (the unit of gearlib's check at a switch)
        for e in res.events:
            if e.component == name and e.to_mode == STUCK and e.from_mode != STUCK:
                k = int(np.searchsorted(res.time, e.time))  # first sample at the event: before it
                out["lock_with_slip"] = max(out.get("lock_with_slip", 0.0),
                                            abs(float(w[k])) / (wnom * tol))
                out["lock_slip_sum"] = out.get("lock_slip_sum", 0.0) + abs(float(w[k]))
        fr = mode == FREE
        if np.any(fr):
            worst["free_torque"] = max(worst["free_torque"], float(np.max(np.abs(tau[fr]))))
    out.update(worst)
    if spec.get("free"):
        nodes = list(zip(info["nodes"], info["J"], strict=True))
        L = sum(J * res[f"{n}.w"] for n, J in nodes)
        scale = float(np.max(sum(J * np.abs(res[f"{n}.w"]) for n, J in nodes)))
        out["momentum_drift"] = float(np.max(np.abs(L - L[0]))) / scale if scale > 0 else 0.0
        # a lock drops the slip left within the event tolerance (at most LOCK_SLIP of them):
        # sum J w may change by up to max(J) times that slip at each lock
        out["momentum_lock_slack"] = (max(info["J"]) * out.get("lock_slip_sum", 0.0) / scale
                                      if scale > 0 else 0.0)
    return out


def task_run(req):
    def go():
        sim, res, info = _simulate(req["spec"], req.get("mutation"))
        return check_properties(sim, res, info, req["spec"])
    return _outcome(go)


def _same(a, b):
    """Two results identical to the bit: samples, values, modes, events and energy integrals."""
    import numpy as np
    return bool(a.names == b.names and np.array_equal(a.time, b.time)
                and np.array_equal(a.values(), b.values(), equal_nan=True)
                and np.array_equal(a._modes, b._modes) and a.events == b.events
                and all(np.array_equal(a[n], b[n]) for n in ("energy.stored", "energy.supplied",
                                                               "energy.dissipated")))


def task_twice(req):
    """Build twice, run each; and run one simulator twice. Report whether all agree exactly."""
    def go():
        sim1, r1, _ = _simulate(req["spec"], **SIM_EXACT)
        sim2, r2, _ = _simulate(req["spec"], **SIM_EXACT)
        r3 = sim1.run(req["spec"]["t_end"])
        return {"status": "ok", "events": len(r1.events), "built_twice": _same(r1, r2),
                "run_twice": _same(r1, r3)}
    return _outcome(go)


def task_double(req):
    """A doubled connection must change nothing: the original and the doubled model end alike
    (both run, with identical results, or both raise the same error)."""
    runs = []

    def go(mutation):
        def run():
            runs.append(_simulate(req["spec"], mutation, **SIM_EXACT)[1])
            return {"status": "ok", "events": len(runs[-1].events)}
        return run
    original = _outcome(go(None))
    out = dict(_outcome(go(req["mutation"])), original=original)
    if original["status"] == out["status"] == "ok":
        out["same"] = _same(*runs)
    return out


def task_build(req):
    """Only build and reduce (Simulator construction): for mutations that must fail early."""
    import gearlib

    def go():
        model, _ = build(req["spec"], req["mutation"])
        gearlib.Simulator(model, **SIM)
        return {"status": "ok"}
    return _outcome(go)


TASKS = {"run": task_run, "twice": task_twice, "double": task_double, "build": task_build}


def worker_main():
    """Serve tasks: one JSON request per stdin line, one JSON reply per line on the real stdout
    (fd 1 is pointed at stderr so that nothing else can corrupt the protocol)."""
    proto = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    import warnings
    warnings.simplefilter("ignore")
    import gearlib  # noqa: F401  (import before the first request)
    proto.write(json.dumps({"status": "ready"}) + "\n")
    proto.flush()
    for line in sys.stdin:
        req = json.loads(line)
        try:
            out = TASKS[req["task"]](req)
        except BaseException:  # a crash: report it, keep serving
            out = {"status": "crash", "traceback": traceback.format_exc()[-4000:]}
        proto.write(json.dumps(out) + "\n")
        proto.flush()


if __name__ == "__main__" and "--worker" in sys.argv:
    worker_main()
    sys.exit(0)


# ---- the tests ----------------------------------------------------------------------------------
import pytest  # noqa: E402
from hypothesis import assume, event, example, given, note, settings, strategies as st  # noqa: E402

BUDGET = float(os.environ.get("GEARLIB_FUZZ_BUDGET", "60"))
N = settings.default.max_examples  # per-test counts scale with the profile (ci: 50)
LOCK_SLIP = 50.0  # slip allowed at a lock, in event tolerances of the slip-speed nominal


class Worker:
    """A worker process serving tasks, replaced after a hang or a crash."""

    def __init__(self):
        self.proc = None
        self.log = None

    def start(self):
        if self.log is not None:
            self.log.close()
        self.log = tempfile.TemporaryFile()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--worker"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self.log, text=True, env=env, bufsize=1)
        ready = self._read(120.0)
        if ready is None or ready.get("status") != "ready":
            raise RuntimeError(f"fuzz worker did not start: {self.stderr_tail()}")

    def stderr_tail(self):
        if self.log is None:
            return ""
        self.log.seek(0)
        return self.log.read().decode(errors="replace")[-3000:]

    def _read(self, timeout):
        r, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not r:
            return None
        line = self.proc.stdout.readline()
        if not line:
            return {"status": "crash", "traceback": f"worker exited ({self.proc.poll()}): "
                                                     f"{self.stderr_tail()}"}
        return json.loads(line)

    def stop(self):
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            for f in (self.proc.stdin, self.proc.stdout):
                f.close()
            self.proc = None

    def close(self):
        self.stop()
        if self.log is not None:
            self.log.close()
            self.log = None

    def call(self, task, budget=BUDGET, **req):
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        self.log.seek(0)
        self.log.truncate()
        t0 = time.monotonic()
        self.proc.stdin.write(json.dumps(dict(req, task=task)) + "\n")
        self.proc.stdin.flush()
        out = self._read(budget)
        if out is None:
            self.stop()
            out = {"status": "hang", "budget": budget}
        elif out["status"] == "crash":
            self.stop()
        _log_case(task, req, out, time.monotonic() - t0)
        return out


def _log_case(task, req, out, seconds):
    """With ``GEARLIB_FUZZ_LOG=path``: one JSON line per case (test, task, outcome, seconds), so
    that a fuzzing session can say how many cases it ran and what they gave."""
    path = os.environ.get("GEARLIB_FUZZ_LOG")
    if not path:
        return
    test = os.environ.get("PYTEST_CURRENT_TEST", "").split("::")[-1].split(" ")[0]
    rec = {"time": round(time.time(), 3), "test": test, "task": task, "status": out["status"],
           "cls": out.get("cls"), "seconds": round(seconds, 3), "mutation": req.get("mutation"),
           **{k: out[k] for k in ("events", "energy_error", "energy_floor", "lock_with_slip") if k in out}}
    with open(path, "a") as f:
        f.write(json.dumps(rec) + "\n")


_WORKER = Worker()


@pytest.fixture(scope="module")
def worker():
    yield _WORKER
    _WORKER.close()


#: The error classes a valid model may end in: its integration failed, or its mode switches ran
#: over the event budget (chatter). Every other gearlib error rejects the model, and the
#: drivetrains below are valid by construction (every connection made, parameters in range, no
#: fixed start speed on the driven side of a gear), so for them it is a failure of the property.
RUN_ERRORS = ("SimulationError", "EventBudgetError")
ALL_ERRORS = ("ModelError", "ParameterError", "ConnectorError", "StructureError") + RUN_ERRORS


def expect_finished(out, spec, accept=RUN_ERRORS):
    """The universal property: finished, or a gearlib error of a class in ``accept``; never a
    hang or a crash."""
    note(f"spec = {json.dumps(spec)}")
    note(f"outcome = {json.dumps(out)[:3000]}")
    assert out["status"] != "hang", f"over the {out['budget']} s budget (hang)"
    assert out["status"] != "crash", out.get("traceback")
    assert out["status"] in ("ok", "error"), out
    if out["status"] == "error":
        assert out["cls"] in accept, out
        part = out.get("partial")
        if part is not None:
            assert part["finite"], "partial result holds NaN/inf"
            assert not part["complete"]
    event(f"outcome: {out['status']}" + (f" {out['cls']}" if out["status"] == "error" else ""))


def expect_properties(out, spec, accept=RUN_ERRORS):
    expect_finished(out, spec, accept)
    if out["status"] != "ok":
        return
    assert out["finite"], "NaN/inf in the results"
    # a clutch or brake may lock only when its slip is at rest: lock events are located within
    # ~3 event tolerances of w_rel = 0, and gearlib accepts a switch into STUCK at most
    # LOCK_SLIP tolerances away (gearlib.transition.LOCK_SLIP); more is a lock while slipping,
    # which drops the slip and its energy (test_clutch_engaging_with_slip_slides_...)
    assert out.get("lock_with_slip", 0.0) <= LOCK_SLIP, (
        f"an element locked while slipping at {out['lock_with_slip']:.3g} event tolerances of "
        f"its slip-speed nominal")
    # time never decreases, except by rounding where a chunk ends on a breakpoint (pinned by
    # test_time_does_not_run_backwards_at_a_breakpoint)
    assert out["time_reversal"] <= 4 * sys.float_info.epsilon * spec["t_end"], "time runs backwards"
    assert out["energy_error"] <= 1e-6 + out.get("energy_floor", 0.0), (
        f"energy balance off by {out['energy_error']:.3g} of the throughput")
    assert out["dissipation_decrease"] <= FLOOR_ATOL, (
        f"dissipated energy decreases by {out['dissipation_decrease']:.3g} integrator tolerances")
    assert out["stuck_excess"] <= 0, (
        f"a stuck element exceeds its capacity by {out['stuck_excess']:.3g} (of its nominal torque)")
    assert out["sliding_push"] <= 0, f"a sliding element drives its slip ({out['sliding_push']:.3g})"
    assert out["free_torque"] == 0
    assert out.get("capacity_mismatch", 0.0) <= 1e-12, "tau0_max is not peak mu0 cgeo fn"
    if "momentum_drift" in out:
        assert out["momentum_drift"] <= 1e-7 + out.get("momentum_lock_slack", 0.0), (
            f"angular momentum drifts by {out['momentum_drift']:.3g}")
    event(f"events: {'0' if not out['events'] else '1-9' if out['events'] < 10 else '10+'}")


# ---- strategies ---------------------------------------------------------------------------------
# the choices of the generator, named once: drivetrains() draws from them and branches() labels
# them, so that a branch added to one is missing from the tallies until something draws it
EDGE_KINDS = ("spring", "damper", "gear", "clutch")
FREE_EDGE_KINDS = ("spring", "damper", "clutch")  # a free tree: no gears (they take torque)
SCHEDULE_KINDS = ("const", "step", "ramp", "table", "sine")
DRIVE_KINDS = ("torque", "speed")
DRIVE_COUNTS = (0, 1, 1, 2)
DELTAS = (1.0, 2.0)


def log_uniform(lo, hi):
    """Floats spread evenly over the decades from 10^lo to 10^hi."""
    return st.floats(lo, hi).map(lambda e: float(f"{10.0 ** e:.6g}"))


def schedule(t_end, lo=0.0, hi=1.0, allow_sine=True):
    """A signal schedule (normal force or drive) with values roughly in [lo, hi]."""
    val = st.floats(lo, hi).map(lambda v: round(v, 4))
    time = st.floats(0.0, t_end).map(lambda v: round(v, 4))
    kinds = {
        "const": st.builds(lambda k: {"kind": "const", "k": k}, val),
        "step": st.builds(lambda o, h, s: {"kind": "step", "offset": o, "height": round(h - o, 4),
                                           "start": s}, val, val, time),
        "ramp": st.builds(lambda o, h, s, d: {"kind": "ramp", "offset": o,
                                              "height": round(h - o, 4), "start": s, "duration": d},
                          val, val, time, st.floats(0.01, t_end).map(lambda v: round(v, 4))),
        "table": st.integers(2, 5).flatmap(lambda n: st.builds(
            lambda ts, vs: {"kind": "table", "times": sorted(ts), "values": vs},
            st.lists(time, min_size=n, max_size=n, unique=True), st.lists(val, min_size=n, max_size=n))),
        "sine": st.builds(lambda o, a, f, p: {"kind": "sine", "offset": o, "amplitude": a,
                                              "f": f, "phase": p},
                          val, st.floats(0.0, (hi - lo) / 2).map(lambda v: round(v, 4)),
                          st.floats(0.5, 20.0).map(lambda v: round(v, 3)),
                          st.floats(0.0, 6.3).map(lambda v: round(v, 3))),
    }
    assert set(kinds) == set(SCHEDULE_KINDS)
    return st.one_of([kinds[k] for k in SCHEDULE_KINDS if allow_sine or k != "sine"])


@st.composite
def friction(draw, J_scale):
    """Friction parameters; the capacity is tied to the inertias so that runs stay cheap, while
    cgeo and fn_max themselves span several decades."""
    mu_k = round(draw(st.floats(0.05, 0.6)), 4)
    stribeck = draw(st.booleans())
    cgeo = draw(log_uniform(-2, 0))
    # torque capacity ~ J_scale * (1 .. 1e3) rad/s^2
    cap = J_scale * draw(log_uniform(0, 3))
    fn_max = float(f"{cap / (mu_k * cgeo):.6g}")
    return {"mu_k": mu_k, "mu_s": round(mu_k * draw(st.floats(1.0, 1.6)), 4) if stribeck else None,
            "w_stb": draw(log_uniform(-1, 1)), "delta": draw(st.sampled_from(DELTAS)),
            "peak": round(draw(st.floats(1.0, 1.5)), 4), "cgeo": cgeo, "fn_max": fn_max}


@st.composite
def drivetrains(draw, free=False, max_nodes=5, need_edge=None):
    """A random valid drivetrain spec: a tree (often a chain) of inertias.

    ``free``: no gears, brakes, drives or grounds (no external torque: momentum is conserved).
    ``need_edge``: one edge (drawn) is of this kind.
    """
    t_end = round(draw(st.floats(0.1, 0.6)), 3)
    n = draw(st.integers(2, max_nodes))
    J = [draw(log_uniform(-3, 1)) for _ in range(n)]
    chainlike = draw(st.booleans())
    forced = draw(st.integers(1, n - 1)) if need_edge else None
    nodes, edges = [], []
    geared = set()
    for k in range(n):
        nodes.append({"J": J[k], "w0": None})
    for k in range(1, n):
        p = k - 1 if chainlike else draw(st.integers(0, k - 1))
        kinds = list(FREE_EDGE_KINDS) if free else list(EDGE_KINDS) + ["clutch"]
        kind = need_edge if k == forced else draw(st.sampled_from(kinds))
        Jm = min(J[p], J[k])
        e = {"kind": kind, "a": p, "b": k}
        if kind == "spring":
            omega = draw(log_uniform(0.5, 2.5))  # natural frequency of the pair [rad/s]
            e["c"] = float(f"{Jm * omega ** 2:.6g}")
            e["d"] = 0.0 if draw(st.booleans()) else float(f"{2 * Jm * omega * draw(log_uniform(-3, 0)):.6g}")
        elif kind == "damper":
            e["d"] = float(f"{Jm * draw(log_uniform(-1, 2)):.6g}")
        elif kind == "gear":
            e["ratio"] = draw(st.sampled_from([-1.0, 1.0])) * draw(log_uniform(-0.7, 0.7))
            geared.add(k)
        else:
            e["fric"] = draw(friction(Jm))
            e["fn"] = draw(schedule(t_end, -0.2, 1.0))
        edges.append(e)
    # fixed start speeds: not on the driven side of a gear (its speed follows from the other)
    for k in range(n):
        if k not in geared and draw(st.integers(0, 4)):  # mostly given
            nodes[k]["w0"] = round(draw(st.floats(-50.0, 50.0)), 3)
    spec = {"t_end": t_end, "nodes": nodes, "edges": edges, "free": free}
    if not free:
        Jtot = sum(J)
        spec["brakes"] = [{"node": draw(st.integers(0, n - 1)), "fric": draw(friction(Jtot)),
                           "fn": draw(schedule(t_end, -0.2, 1.0))}
                          for _ in range(draw(st.integers(0, 1)))]
        spec["grounds"] = []
        for _ in range(draw(st.integers(0, 1))):
            i = draw(st.integers(0, n - 1))
            omega = draw(log_uniform(0.5, 2.0))
            spec["grounds"].append({"node": i, "c": float(f"{J[i] * omega ** 2:.6g}"),
                                    "d": float(f"{J[i] * omega * draw(log_uniform(-2, 0)):.6g}")})
        drives = []
        for _ in range(draw(st.sampled_from(DRIVE_COUNTS))):
            i = draw(st.integers(0, n - 1))
            T = Jtot * draw(log_uniform(0, 2.5))
            if draw(st.sampled_from(DRIVE_KINDS)) == "torque":
                drives.append({"node": i, "kind": "torque", "signal": draw(schedule(t_end, -T, T))})
            else:
                kp = float(f"{Jtot * draw(log_uniform(0, 2)):.6g}")
                drives.append({"node": i, "kind": "speed", "kp": kp,
                               "kI": float(f"{kp * draw(log_uniform(-1, 1)):.6g}"),
                               "setpoint": draw(schedule(t_end, -50.0, 50.0, allow_sine=False))})
        spec["drives"] = drives
    return spec


def cut_target(spec, ends):
    """What cutting a flange connection between components ``ends`` leaves open: "source" (a
    torque source's or a speed sensor's flange: nothing to act on or to measure, an
    over-determined model), "clutch" (one side of a clutch: massless, so valid in some modes
    only) or "element" (a shaft's, a gear's, a brake's or a ground's flange: it dangles, carries
    no torque, and the model is valid)."""
    if any(e.startswith(("drive", "dspeed")) for e in ends):
        return "source"
    if any(e[0] == "e" and e[1:].isdigit() and spec["edges"][int(e[1:])]["kind"] == "clutch"
           for e in ends):
        return "clutch"
    return "element"


def short_conflict(spec, edge):
    """Whether rigidly joining the two ends of edge ``edge`` makes fixed start speeds disagree.

    The inertias joined rigidly (by the join and by gears, ``w_a = ratio w_b``) have speeds in
    fixed proportions; fixed start speeds that do not fit them contradict each other in every
    mode. (Clutches and brakes can always slide, grounds and drives are not rigid.)"""
    links = [(e["a"], e["b"], e["ratio"]) for e in spec["edges"] if e["kind"] == "gear"]
    links.append((spec["edges"][edge]["a"], spec["edges"][edge]["b"], 1.0))
    factor = {}  # node -> (root, f) with w_node = f w_root
    for root in range(len(spec["nodes"])):
        if root in factor:
            continue
        factor[root] = (root, 1.0)
        todo = [root]
        while todo:
            i = todo.pop()
            f = factor[i][1]
            for a, b, r in links:
                for x, y, g in ((a, b, 1.0 / r), (b, a, r)):  # w_b = w_a / r, w_a = r w_b
                    if x == i and y not in factor:
                        factor[y] = (root, f * g)
                        todo.append(y)
    implied = {}
    for i, n in enumerate(spec["nodes"]):
        if n["w0"] is not None:
            root, f = factor[i]
            v = n["w0"] / f
            if root in implied and abs(implied[root] - v) > 1e-9 * (1 + abs(implied[root])):
                return True
            implied.setdefault(root, v)
    return False


# ---- what a property drew and how it ended ------------------------------------------------------
def branches(spec):
    """The generator branches ``spec`` took, as labels. Read off the spec itself, so that a drawn
    spec and an explicit example are labelled alike."""
    labels = set()
    degree = Counter()
    for e in spec["edges"]:
        degree[e["a"]] += 1
        degree[e["b"]] += 1
        labels.add(f"edge {e['kind']}")
        if e["kind"] == "spring":
            labels.add("spring undamped" if e["d"] == 0 else "spring damped")
        elif e["kind"] == "gear":
            labels.add("gear reversing" if e["ratio"] < 0 else "gear")
    labels.add("shape branched" if max(degree.values()) > 2 else "shape chain")
    labels.update("start speed " + ("fixed" if n["w0"] is not None else "free")
                  for n in spec["nodes"])
    frictions = [e["fric"] for e in spec["edges"] if e["kind"] == "clutch"]
    signals = [e["fn"] for e in spec["edges"] if e["kind"] == "clutch"]
    if not spec["free"]:
        labels.update({f"brakes {len(spec['brakes'])}", f"grounds {len(spec['grounds'])}",
                       f"drives {len(spec['drives'])}"})
        frictions += [b["fric"] for b in spec["brakes"]]
        signals += [b["fn"] for b in spec["brakes"]]
        for d in spec["drives"]:
            labels.add(f"drive {d['kind']}")
            signals.append(d["signal"] if d["kind"] == "torque" else d["setpoint"])
    for f in frictions:
        labels.add("friction " + ("with mu_s" if f["mu_s"] is not None else "without mu_s"))
        labels.add(f"friction delta {f['delta']:g}")
    labels.update(f"schedule {s['kind']}" for s in signals)
    return labels


def generator_branches(free=False):
    """Every label :func:`branches` gives to the specs of ``drivetrains(free=free)``."""
    labels = {f"edge {k}" for k in (FREE_EDGE_KINDS if free else EDGE_KINDS)}
    labels |= {"spring undamped", "spring damped", "shape chain", "shape branched",
               "start speed fixed", "start speed free",
               "friction with mu_s", "friction without mu_s"}
    labels |= {f"friction delta {d:g}" for d in DELTAS} | {f"schedule {k}" for k in SCHEDULE_KINDS}
    if not free:
        labels |= {"gear", "gear reversing", "brakes 0", "brakes 1", "grounds 0", "grounds 1"}
        labels |= {f"drives {k}" for k in DRIVE_COUNTS} | {f"drive {k}" for k in DRIVE_KINDS}
    return labels


#: The least share of a property's examples meant to run that must run to the end with every
#: check passed; the others may end only in a SimulationError (RUN_ERRORS). The models meant to
#: run are valid: the drivetrains, the same with a connection doubled, or with a spring or a
#: damper shorted where the fixed start speeds agree. Measured (2026-12-22) on random draws of
#: the generator: 599 of 600 drivetrains and free trees ran to the end, and 174 of 174 such
#: shorted ones; none ended in a SimulationError. (The one other raised a ModelError, which no
#: valid model may: gearlib's start-mode search gave up after its budget of 300 combinations on
#: a model with five friction elements that has a consistent start mode; a gearlib finding.)
#: 95 % is far above what a gearlib that fails its models gives (a build failing every model
#: with a clutch or brake in a SimulationError passed the old file, and fails this check), and
#: leaves room for the rare SimulationError of a long-profile session. A flange connection cut
#: next to a shaft, a gear, a brake or a ground leaves a valid model too: 487 of 487 ran (and
#: 85 of 85 cut next to a source or a sensor raised a StructureError; of 128 cut next to a
#: clutch, 99 ran, the others raised StructureError, SimulationError or ModelError).
MIN_COMPLETE = 0.95
#: The least share of completed runs with a mode switch, so that a property checks switching at
#: all (measured on random draws: 31 % of drivetrains, 22 % of free trees; every explicit
#: example with a clutch or a brake switches)
MIN_SWITCHING = 0.05


class Tally:
    """How the examples of one property ended and which branches they took, checked once the
    property has drawn all of them (:meth:`expect`), in the same test, so that it holds however
    pytest distributes the tests."""

    def __init__(self, name):
        self.name = name
        self.outcomes = Counter()  # examples meant to run: "ok" (ran to the end, checks passed)
        self.others = Counter()  # the others (meant to be rejected, or either): their outcomes
        self.branches = Counter()
        self.switching = 0  # completed runs with at least one mode switch

    def add(self, out, labels=(), runs=True):
        key = "ok" if out["status"] == "ok" else out.get("cls") or out["status"]
        (self.outcomes if runs else self.others)[key] += 1
        self.branches.update(labels)
        if out["status"] == "ok" and out.get("events"):
            self.switching += 1

    def summary(self):
        n = sum(self.outcomes.values())
        return {"property": self.name, "examples": n + sum(self.others.values()),
                "meant_to_run": n, "outcomes": dict(self.outcomes), "others": dict(self.others),
                "complete": round(self.outcomes["ok"] / n, 3) if n else None,
                "switching": self.switching, "branches": dict(sorted(self.branches.items()))}

    def expect(self, min_complete=None, branches=(), min_switching=None):
        info = self.summary()
        print(json.dumps(info))
        path = os.environ.get("GEARLIB_FUZZ_LOG")
        if path:
            with open(path, "a") as f:
                f.write(json.dumps(dict(info, time=round(time.time(), 3), tally=True)) + "\n")
        assert info["examples"] > 0, f"{self.name}: no example was drawn"
        n, ok = info["meant_to_run"], self.outcomes["ok"]
        if min_complete is not None:
            assert n > 0 and ok >= min_complete * n, (
                f"{self.name}: {ok} of {n} examples ran to the end ({dict(self.outcomes)}), fewer "
                f"than {min_complete:.0%}")
        if min_switching is not None:
            assert self.switching >= min_switching * ok, (
                f"{self.name}: {self.switching} of {ok} completed runs switched modes, fewer than "
                f"{min_switching:.0%}")
        missing = sorted(set(branches) - set(self.branches))
        assert not missing, f"{self.name}: branches never drawn: {missing}"
        unknown = sorted(set(self.branches) - set(branches))
        assert not unknown, f"{self.name}: branches drawn but not declared: {unknown}"


# ---- explicit examples: every branch of the generator, whatever hypothesis draws ---------------
_STRIBECK = {"mu_k": 0.4, "mu_s": 0.5, "w_stb": 1.0, "delta": 2.0, "peak": 1.2, "cgeo": 0.5,
             "fn_max": 20.0}  # holds up to 6 N m
_PLAIN = {"mu_k": 0.3, "mu_s": None, "w_stb": 2.0, "delta": 1.0, "peak": 1.0, "cgeo": 1.0,
          "fn_max": 10.0}  # holds up to 3 N m
_TABLE = {"kind": "table", "times": [0.0, 0.1, 0.2], "values": [0.2, 1.0, 0.5]}
_SINE = {"kind": "sine", "offset": 0.5, "amplitude": 0.3, "f": 5.0, "phase": 0.0}
_NONE = {"brakes": [], "grounds": [], "drives": []}
# small models (at most one friction element each: the cost of a model grows with them), each
# switching modes where it has one
COVER = [
    # a chain: an undamped spring, a reversing gear; a ground and both kinds of drive
    {"t_end": 0.3, "free": False, "nodes": [{"J": 0.5, "w0": 10.0}, {"J": 1.0, "w0": None},
                                            {"J": 0.2, "w0": None}],
     "edges": [{"kind": "spring", "a": 0, "b": 1, "c": 50.0, "d": 0.0},
               {"kind": "gear", "a": 1, "b": 2, "ratio": -2.0}],
     "brakes": [], "grounds": [{"node": 0, "c": 20.0, "d": 1.0}],
     "drives": [{"node": 0, "kind": "torque",
                 "signal": {"kind": "ramp", "offset": 0.0, "height": 5.0, "start": 0.05,
                            "duration": 0.1}},
                {"node": 2, "kind": "speed", "kp": 3.0, "kI": 3.0,
                 "setpoint": {"kind": "step", "offset": 0.0, "height": 10.0, "start": 0.1}}]},
    # a star: a damped spring, a gear, a damper; one drive
    {"t_end": 0.3, "free": False,
     "nodes": [{"J": 1.0, "w0": 5.0}, {"J": 0.1, "w0": 0.0}, {"J": 0.5, "w0": None},
               {"J": 0.2, "w0": None}],
     "edges": [{"kind": "spring", "a": 0, "b": 1, "c": 100.0, "d": 0.5},
               {"kind": "gear", "a": 0, "b": 2, "ratio": 1.5},
               {"kind": "damper", "a": 0, "b": 3, "d": 0.3}],
     "brakes": [], "grounds": [], "drives": [{"node": 2, "kind": "torque",
                                              "signal": {"kind": "const", "k": 1.0}}]},
    # a clutch (with mu_s) that locks
    dict(_NONE, t_end=0.3, free=False, nodes=[{"J": 0.2, "w0": 3.0}, {"J": 0.4, "w0": 0.0}],
         edges=[{"kind": "clutch", "a": 0, "b": 1, "fric": _STRIBECK, "fn": _TABLE}]),
    # a brake (without mu_s) that stops a damped pair
    dict(_NONE, t_end=0.3, free=False, nodes=[{"J": 0.2, "w0": 2.0}, {"J": 0.3, "w0": 1.0}],
         edges=[{"kind": "damper", "a": 0, "b": 1, "d": 0.2}],
         brakes=[{"node": 1, "fric": _PLAIN, "fn": _SINE}]),
]
FREE_COVER = [
    # a chain: an undamped spring, a clutch (with mu_s) that locks
    {"t_end": 0.3, "free": True, "nodes": [{"J": 0.5, "w0": 10.0}, {"J": 1.0, "w0": None},
                                           {"J": 0.2, "w0": 1.0}],
     "edges": [{"kind": "spring", "a": 0, "b": 1, "c": 50.0, "d": 0.0},
               {"kind": "clutch", "a": 1, "b": 2, "fric": _STRIBECK, "fn": _TABLE}]},
    # a star: a damped spring, a damper, a clutch (without mu_s) that locks
    {"t_end": 0.3, "free": True,
     "nodes": [{"J": 1.0, "w0": 5.0}, {"J": 0.1, "w0": 0.0}, {"J": 0.3, "w0": None},
               {"J": 0.2, "w0": 4.0}],
     "edges": [{"kind": "spring", "a": 0, "b": 1, "c": 100.0, "d": 0.5},
               {"kind": "damper", "a": 0, "b": 2, "d": 0.3},
               {"kind": "clutch", "a": 0, "b": 3, "fric": _PLAIN, "fn": _SINE}]},
] + [  # a clutch at each of the other normal forces
    {"t_end": 0.3, "free": True, "nodes": [{"J": 0.3, "w0": 1.0}, {"J": 0.3, "w0": -0.5}],
     "edges": [{"kind": "clutch", "a": 0, "b": 1, "fric": _PLAIN, "fn": fn}]}
    for fn in ({"kind": "const", "k": 0.5},
               {"kind": "step", "offset": 0.1, "height": 0.6, "start": 0.05},
               {"kind": "ramp", "offset": 0.0, "height": 1.0, "start": 0.0, "duration": 0.2})]


def with_examples(specs):
    """Decorator: ``specs`` as explicit examples of a property (run first, in every profile)."""
    def deco(fn):
        for s in reversed(specs):
            fn = example(spec=s)(fn)
        return fn
    return deco


# ---- properties ---------------------------------------------------------------------------------
# Each test runs its hypothesis property (examples drawn, each checked), then checks the tally of
# all of them: the share that ran to the end, the share that switched modes, the branches drawn.
@settings(max_examples=N)
@with_examples(COVER)
@given(spec=drivetrains())
def _random_drivetrains(worker, tally, spec):
    out = worker.call("run", spec=spec)
    tally.add(out, branches(spec))
    expect_properties(out, spec)


def test_random_drivetrains_finish_with_their_physics_intact(worker):
    tally = Tally("random drivetrains")
    _random_drivetrains(worker, tally)
    tally.expect(MIN_COMPLETE, generator_branches(), MIN_SWITCHING)


@settings(max_examples=max(2, N // 3))
@with_examples(FREE_COVER)
@given(spec=drivetrains(free=True))
def _free_trees(worker, tally, spec):
    out = worker.call("run", spec=spec)
    tally.add(out, branches(spec))
    expect_properties(out, spec)
    if out["status"] == "ok":
        assert "momentum_drift" in out


def test_free_trees_conserve_angular_momentum(worker):
    tally = Tally("free trees")
    _free_trees(worker, tally)
    tally.expect(MIN_COMPLETE, generator_branches(free=True), MIN_SWITCHING)


@settings(max_examples=max(2, N // 6))
@with_examples(COVER)
@given(spec=drivetrains(max_nodes=3))
def _built_twice(worker, tally, spec):
    out = worker.call("twice", spec=spec, budget=3 * BUDGET)
    tally.add(out, branches(spec))
    expect_finished(out, spec)
    if out["status"] == "ok":
        assert out["built_twice"], "two builds of one model differ"
        assert out["run_twice"], "two runs of one simulator differ"


def test_same_model_built_twice_gives_identical_results(worker):
    tally = Tally("built twice")
    _built_twice(worker, tally)
    tally.expect(MIN_COMPLETE, generator_branches(), MIN_SWITCHING)


#: mutation variants of a valid drivetrain (of at most four inertias): the error each must
#: raise when built (class, words of its message), or None where it may run; its examples as a
#: share of the profile's count (a variant that runs costs about ten times one that only
#: builds); its explicit examples (spec, pick) and the branches these guarantee
VARIANTS = {
    "cut_signal": (("ConnectorError", ("not connected", "no source")), 1 / 3),
    "wrong_domain": (("ConnectorError", ("cannot connect",)), 1 / 3),
    "join_inertia": (("StructureError", ("over-determined",)), 1 / 3),
    "cut_flange": (None, 1 / 10),
    "short_spring": (None, 1 / 10),
    "short_damper": (None, 1 / 10),
    "double_flange": (None, 1 / 10),
    "double_signal": (None, 1 / 10),
}
VARIANT_BRANCHES = {
    "cut_flange": {"cut source", "cut clutch", "cut element"},
    "short_spring": {"start speeds conflict", "start speeds agree"},
    "short_damper": {"start speeds conflict", "start speeds agree"},
}
VARIANT_EXAMPLES = {
    # a torque source's and a speed sensor's flange, a clutch's, a brake's
    "cut_flange": [(COVER[0], 6), (COVER[0], 8), (COVER[2], 0), (COVER[3], 2)],
    # a shorted edge whose two ends have fixed start speeds that agree, or not
    "short_spring": [(COVER[0], 0), (COVER[1], 0)],
    "short_damper": [(COVER[1], 0), (COVER[3], 0)],
}


def _mutated(variant):
    """The property of one variant (a function of its own, so its own derandomized draws)."""
    must, share = VARIANTS[variant]
    short = variant[len("short_"):] if variant.startswith("short_") else None

    def prop(worker, tally, spec, pick):
        info = build(spec)[1]
        conns = info["connections"]
        signal_idx = [k for k, s in enumerate(conns) if s]
        flange_idx = [k for k, s in enumerate(conns) if not s]
        if variant in ("cut_signal", "double_signal"):
            assume(signal_idx)
        if variant == "cut_signal":
            mut = {"drop": signal_idx[pick % len(signal_idx)]}
        elif variant in ("wrong_domain", "join_inertia"):
            mut = {variant: pick % len(spec["nodes"])}
        elif variant == "cut_flange":
            mut = {"drop": flange_idx[pick % len(flange_idx)]}
            target = cut_target(spec, info["ends"][pick % len(flange_idx)])
        elif short:
            edges = [k for k, e in enumerate(spec["edges"]) if e["kind"] == short]
            mut = {"short_edge": edges[pick % len(edges)]}
        else:
            idx = signal_idx if variant == "double_signal" else flange_idx
            mut = {"double": idx[pick % len(idx)]}
        note(f"mutation = {mut}")
        if must is not None:  # a malformed model: rejected when it is built, by the right error
            out = worker.call("build", spec=spec, mutation=mut)
            tally.add(out, runs=False)
            note(f"outcome = {out}")
            cls, words = must
            assert out["status"] == "error" and out["cls"] == cls, out
            assert any(w in out["msg"] for w in words), out
            if variant == "wrong_domain":
                assert "rotational" in out["msg"], out
        elif variant.startswith("double_"):  # nothing changes: the same outcome, the same results
            out = worker.call("double", spec=spec, mutation=mut, budget=2 * BUDGET)
            tally.add(out)
            expect_finished(out, spec)
            orig = out["original"]
            assert (orig["status"], orig.get("cls")) == (out["status"], out.get("cls")), (
                "a doubled connection changed the outcome")
            if out["status"] == "ok":
                assert out["same"], "a doubled connection changed the results"
        elif short:  # valid, unless the rigid join contradicts fixed start speeds
            conflict = short_conflict(spec, mut["short_edge"])
            out = worker.call("run", spec=spec, mutation=mut)
            tally.add(out, ["start speeds conflict" if conflict else "start speeds agree"],
                      runs=not conflict)
            if conflict:
                note(f"outcome = {out}")
                assert out["status"] == "error" and out["cls"] == "ModelError", out
                assert "fixed start values conflict" in out["msg"], out
            else:
                expect_properties(out, spec)
        else:  # a cut flange: valid or not by what it leaves open (cut_target)
            out = worker.call("run", spec=spec, mutation=mut)
            tally.add(out, [f"cut {target}"], runs=target == "element")
            if target == "source":
                note(f"outcome = {out}")
                assert out["status"] == "error" and out["cls"] == "StructureError", out
            elif target == "clutch":  # runs, or is rejected; if it runs, its physics hold
                expect_properties(out, spec, accept=ALL_ERRORS)
            else:
                expect_properties(out, spec)

    prop.__name__ = prop.__qualname__ = f"mutated_{variant}"
    for spec, pick in reversed(VARIANT_EXAMPLES.get(variant, [])):
        prop = example(spec=spec, pick=pick)(prop)
    # the comparisons of two runs cost twice as much: on smaller models
    specs = drivetrains(max_nodes=3 if variant.startswith("double_") else 4, need_edge=short)
    return settings(max_examples=max(2, round(N * share)))(
        given(spec=specs, pick=st.integers(0, 2 ** 16))(prop))


MUTATED = {v: _mutated(v) for v in VARIANTS}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_malformed_variants_raise_a_gearlib_error(worker, variant):
    """Malformed variants raise the right gearlib error when built. A shorted spring or damper
    runs with its physics intact unless it contradicts fixed start speeds, and then gearlib says
    so; a cut flange runs where it leaves a shaft, gear, brake or ground dangling, is rejected
    where it leaves a source or sensor open, and may be either at a clutch; a doubled connection
    changes nothing."""
    must = VARIANTS[variant][0]
    tally = Tally(f"variant {variant}")
    MUTATED[variant](worker, tally)
    if must is not None:
        tally.expect()
        assert tally.others[must[0]] == sum(tally.others.values()), tally.summary()
    else:
        tally.expect(MIN_COMPLETE, VARIANT_BRANCHES.get(variant, ()))


# ---- regression cases found by fuzzing ----------------------------------------------------------
import numpy as np  # noqa: E402

import gearlib  # noqa: E402
from gearlib import Model  # noqa: E402
from gearlib.components.blocks import Constant, Step  # noqa: E402
from gearlib.components.friction import BACKWARD, FORWARD, FREE, STUCK, Brake, Clutch  # noqa: E402
from gearlib.components.rotational import Inertia, Spring, SpringDamper, Torque  # noqa: E402


def test_time_does_not_run_backwards_at_a_breakpoint():
    """Found by fuzzing (test_random_drivetrains...): two zero-height steps, nothing moves."""
    m = Model("m")
    m.J = Inertia(J=1.0, phi0=0.0, w0=0.0)
    for k, t in ((1, 0.1083), (2, 0.2422)):
        m.add(f"s{k}", Step(start_time=t, height=0.0))
        m.add(f"t{k}", Torque())
        m.connect(m[f"s{k}"].y, m[f"t{k}"].tau)
    m.connect(m.t1.flange, m.J.flange_a)
    m.connect(m.t2.flange, m.J.flange_b)
    res = gearlib.simulate(m, 0.5, dt=0.0025)
    assert np.all(np.diff(res.time) >= 0)


def _engage_against_a_slipping_brake():
    m = Model("m")
    m.A = Inertia(J=1.0, phi0=0.0, w0=1.0)
    m.c = Clutch(mu_k=0.5, cgeo=1.0, fn_max=2.0)  # kinetic torque 1 N m once engaged
    m.B = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.brake = Brake(mu_k=0.5, cgeo=1.0, fn_max=1.25)  # holds at most 0.625 N m
    m.pedal = Step(start_time=0.25)
    m.f = Constant(k=1.0)
    m.connect(m.A.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.B.flange_a)
    m.connect(m.B.flange_b, m.brake.flange_a)
    m.connect(m.pedal.y, m.c.f_normalized)
    m.connect(m.f.y, m.brake.f_normalized)
    return m


def test_clutch_engaging_with_slip_slides_when_the_brake_behind_it_cannot_hold():
    """Found by fuzzing (energy balance off by 100 %). Closed form after the engagement at
    0.25 s: A decelerates at 1 rad/s^2, B (brake sliding) accelerates at (1 - 0.625) rad/s^2."""
    res = gearlib.simulate(_engage_against_a_slipping_brake(), 0.5, energy=True, rtol=1e-10,
                           atol=1e-12)
    assert [(e.component, e.from_mode, e.to_mode) for e in res.events] in (
        [("c", FREE, BACKWARD), ("brake", STUCK, FORWARD)],
        [("brake", STUCK, FORWARD), ("c", FREE, BACKWARD)])
    assert res.final("A.w") == pytest.approx(1.0 - 0.25, rel=1e-9)
    assert res.final("B.w") == pytest.approx(0.375 * 0.25, rel=1e-9)
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    assert np.max(np.abs(E - E[0] - S + D)) < 1e-8


def _dangling(shaft):
    m = Model("m")
    m.J0 = Inertia(J=1.0)
    m.J1 = Inertia(J=1.0)
    m.J2 = Inertia(J=1.0)
    m.s0 = shaft  # its flange_a is left open (a cut connection)
    m.s1 = SpringDamper(c=100.0, d=20.0)
    m.connect(m.s0.flange_b, m.J1.flange_a)
    m.connect(m.J1.flange_b, m.s1.flange_a)
    m.connect(m.s1.flange_b, m.J2.flange_a)
    return m


def test_spring_on_a_free_end_carries_no_torque():
    res = gearlib.simulate(_dangling(Spring(c=100.0)), 0.5)
    assert np.all(res["s0.tau"] == 0) and np.all(np.isfinite(res.values()))


def test_undamped_spring_damper_on_a_free_end():
    """Found by fuzzing (a cut flange connection). Valid: it behaves like the Spring above;
    a StructureError naming s0 would be acceptable too, NaN is not."""
    try:
        res = gearlib.simulate(_dangling(SpringDamper(c=100.0, d=0.0)), 0.5)
    except gearlib.StructureError as exc:
        assert "s0" in str(exc)
    else:
        assert np.all(res["s0.tau"] == 0) and np.all(np.isfinite(res.values()))


def test_lock_slip_tolerance_is_the_simulators():
    """expect_properties allows the slip at a lock that gearlib's mode search accepts."""
    from gearlib.transition import LOCK_SLIP as _LOCK_SLIP
    assert LOCK_SLIP == _LOCK_SLIP


_TWO_CLUTCHES = {  # found by the long fuzz profile (a crash: bare CasADi RuntimeError)
    "t_end": 0.5, "nodes": [{"J": 1.0, "w0": None}, {"J": 1.0, "w0": None}, {"J": 0.0749894, "w0": 22.0}],
    "edges": [{"kind": "clutch", "a": 0, "b": 1,
               "fric": {"mu_k": 0.5, "mu_s": None, "w_stb": 1.0, "delta": 1.0, "peak": 1.0,
                        "cgeo": 1.0, "fn_max": 2.0},
               "fn": {"kind": "const", "k": 0.75}},
              {"kind": "clutch", "a": 1, "b": 2,
               "fric": {"mu_k": 0.5, "mu_s": 0.75, "w_stb": 1.0, "delta": 2.0, "peak": 1.0,
                        "cgeo": 1.0, "fn_max": 149.979},
               "fn": {"kind": "sine", "offset": 0.0, "amplitude": 0.375, "f": 0.5, "phase": 0.0}}],
    "free": False, "brakes": [], "grounds": [{"node": 1, "c": 3162.27, "d": 5.62341}], "drives": []}


def test_integration_failure_while_locating_an_event_is_a_simulation_error(monkeypatch):
    """IDAS failing on an event-location step (a span inside one it has just integrated) is
    reported like any integration failure: a SimulationError with the partial results, never a
    bare CasADi RuntimeError. (The fuzz case below failed there until the linear solver was
    changed; the failure is injected here, on the one-sample calls only location makes.)"""
    import importlib
    run_cls = importlib.import_module("gearlib.simulate")._Run
    integrate = run_cls.integrate

    def failing(self, dae, t, H, X0, z, c, ts, grid=None, max_steps=None):
        if grid == 1:
            raise RuntimeError('IDACalcIC returned "IDA_NO_RECOVERY"')
        return integrate(self, dae, t, H, X0, z, c, ts, grid, max_steps)

    monkeypatch.setattr(run_cls, "integrate", failing)
    with pytest.raises(gearlib.SimulationError, match="while locating an event.*IDA_NO_RECOVERY") as exc:
        _simulate(_TWO_CLUTCHES)
    assert exc.value.result is not None and not exc.value.result.complete
    assert exc.value.result.t_end > 0


def test_two_clutches_around_a_grounded_inertia_simulate(monkeypatch):
    """Found by the long fuzz profile: IDACalcIC failed (NaN in the right-hand side) on every
    step from t = 0.0698 s. The cause was CasADi's sparse QR, then the linear solver gearlib's
    integrators used (it gives NaN for a Jacobian entry of ~1e-156, casadi #2717): clutch e1
    slides at 19-22 w_stb, where its Stribeck term exp(-(w/w_stb)^2) is that small. gearlib now
    runs IDAS with CSparse's LU (``DEFAULT_SOLVER_OPTIONS``) and the run completes with its
    physics intact.

    What is gearlib's, and tested here: every integrator it builds gets that linear solver, a
    user's ``solver_options`` override it, and with 'qr' the run either completes with its
    physics intact (a CasADi with #2717 fixed) or stops with a SimulationError holding finite
    partial results (as with CasADi 3.8), never a bare CasADi error."""
    import casadi
    solvers = []
    real = casadi.integrator

    def spy(*args, **kw):  # the linear solver each integrator gearlib builds is given
        opts = args[-1] if isinstance(args[-1], dict) else kw.get("opts", {})
        solvers.append(opts.get("linear_solver"))
        return real(*args, **kw)

    monkeypatch.setattr(casadi, "integrator", spy)
    for name in ("note", "event"):  # hypothesis's reporting, outside a hypothesis test
        monkeypatch.setitem(globals(), name, lambda *a, **k: None)
    t_end = _TWO_CLUTCHES["t_end"]
    sim, res, info = _simulate(_TWO_CLUTCHES)
    assert solvers and set(solvers) == {"csparse"}
    assert res.complete and res.t_end == pytest.approx(t_end)
    expect_properties(check_properties(sim, res, info, _TWO_CLUTCHES), _TWO_CLUTCHES)
    # the case still reaches what broke 'qr': e1 sliding where exp(-(w/w_stb)^2) (w_stb = 1) is
    # so small that its square is subnormal
    sliding = np.isin(res["e1.mode"], (FORWARD, BACKWARD))
    assert np.any(np.exp(-res["e1.w_rel"][sliding] ** 2) ** 2 < sys.float_info.min)

    solvers.clear()
    try:
        sim, res, info = _simulate(_TWO_CLUTCHES, solver_options={"linear_solver": "qr"})
    except gearlib.SimulationError as exc:
        part = exc.result
        assert part is not None and not part.complete and 0 < part.t_end < t_end
        assert np.all(np.isfinite(part.values()))
    else:
        assert res.complete and res.t_end == pytest.approx(t_end)
        expect_properties(check_properties(sim, res, info, _TWO_CLUTCHES), _TWO_CLUTCHES)
    assert solvers and set(solvers) == {"qr"}

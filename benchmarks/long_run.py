"""Output size, memory and CSV time of long and stiff runs, in a fresh process.

Run as ``python benchmarks/long_run.py CASE [--t-end T]``; prints one JSON line. Cases:

- ``two_inertias``: two inertias joined by a clutch that locks at 2 s (``t_end`` default
  1000 s, dt 1e-3): the simulation's wall time, its samples and signals, the process's peak
  resident memory after the run and after writing every signal to CSV, the CSV's time and size;
- ``stiff_shaft``: one second of an undamped shaft of 1e8 N m/rad between a 1e-4 kg m2 disk
  and a 1 kg m2 load, driven by 2 N m (dt 1e-3): the number of output samples.

Peak memory is the process's high-water mark (``VmHWM``), so each case runs in its own interpreter.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time


def _rss_mb():
    """The process's peak resident memory [MB]: ``VmHWM`` of this address space (Linux), else
    ``ru_maxrss``, which Linux carries over from the parent through fork and exec (a benchmark
    parent that has grown would show its own peak here)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def two_inertias(t_end):
    import gearlib
    from gearlib import Model
    from gearlib.components.blocks import Constant
    from gearlib.components.friction import Clutch
    from gearlib.components.rotational import Inertia
    m = Model("lockup")
    m.J1 = Inertia(J=1.0, phi0=0.0, w0=10.0)
    m.J2 = Inertia(J=2.0, phi0=0.0, w0=0.0)
    m.c = Clutch(mu_k=0.5, cgeo=1.0, fn_max=10.0)
    m.f = Constant(k=1.0)
    m.connect(m.J1.flange_b, m.c.flange_a)
    m.connect(m.c.flange_b, m.J2.flange_a)
    m.connect(m.f.y, m.c.f_normalized)
    sim = gearlib.Simulator(m, dt=1e-3, jit=False)
    sim.run(1.0)  # warm: modes and integrators built
    rss_before = _rss_mb()
    t0 = time.perf_counter()
    res = sim.run(t_end)
    t_sim = time.perf_counter() - t0
    rss_run = _rss_mb()
    path = os.path.join(tempfile.mkdtemp(), "long.csv")
    t0 = time.perf_counter()
    res.to_csv(path)
    t_csv = time.perf_counter() - t0
    out = {"t_end": t_end, "samples": len(res.time), "signals": len(res.signals()),
           "sim_s": t_sim, "csv_s": t_csv, "csv_mb": os.path.getsize(path) / 1e6,
           "rss_before_mb": rss_before, "rss_after_run_mb": rss_run, "rss_after_csv_mb": _rss_mb()}
    os.remove(path)
    return out


def stiff_shaft():
    import gearlib
    from gearlib import Model
    from gearlib.components.rotational import ConstantTorque, Inertia, Spring
    m = Model("stiff")
    m.drive = ConstantTorque(tau_constant=2.0)
    m.disk = Inertia(J=1e-4, phi0=0.0, w0=0.0)
    m.shaft = Spring(c=1e8)
    m.load = Inertia(J=1.0, phi0=0.0, w0=0.0)
    m.connect(m.drive.flange, m.disk.flange_a)
    m.connect(m.disk.flange_b, m.shaft.flange_a)
    m.connect(m.shaft.flange_b, m.load.flange_a)
    t0 = time.perf_counter()
    res = gearlib.Simulator(m, dt=1e-3, jit=False).run(1.0)
    return {"samples": len(res.time), "events": len(res.events), "sim_s": time.perf_counter() - t0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("case", choices=("two_inertias", "stiff_shaft"))
    ap.add_argument("--t-end", type=float, default=1000.0)
    args = ap.parse_args()
    out = two_inertias(args.t_end) if args.case == "two_inertias" else stiff_shaft()
    out["case"] = args.case
    print(json.dumps(out))


if __name__ == "__main__":
    main()

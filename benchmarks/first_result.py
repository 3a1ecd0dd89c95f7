"""Time to first result of one Chariot scenario, in a fresh process.

Run as ``python benchmarks/first_result.py SCENARIO [--jit] [--t-end T]``; prints one JSON line
with the phases (seconds): ``import`` (gearlib and the Chariot system), ``build`` (the model's
components, flattening, the mode-independent reduction: ``model.build()`` + ``Simulator(...)``),
``first_run`` (steady start, building the modes and integrators that occur, the run and its
output evaluation: ``scenarios.run``), ``first_result = build + first_run`` and
``since_script_start`` (from the first line of this script). The parent measures the whole
process wall time (interpreter start-up included) around it.
"""
from __future__ import annotations

import time

T0 = time.perf_counter()

import argparse  # noqa: E402
import json  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--jit", action="store_true", help="jit=True (else jit=False)")
    ap.add_argument("--t-end", type=float, default=None)
    args = ap.parse_args()
    t_import = time.perf_counter()
    from gearlib.simulate import Simulator
    from gearlib.systems.chariot import model, scenarios
    t_built0 = time.perf_counter()
    sim = Simulator(model.build(), rtol=1e-7, atol=1e-9, dt=1e-3, jit=args.jit)
    t_built = time.perf_counter()
    res = scenarios.run(args.scenario, sim, t_end=args.t_end)
    t_done = time.perf_counter()
    print(json.dumps({
        "import": t_built0 - t_import, "build": t_built - t_built0, "first_run": t_done - t_built,
        "first_result": t_done - t_built0, "since_script_start": t_done - T0,
        "events": len(res.events),
        "output_speed_rpm_end": float(res["output_speed_rpm"][-1]),
        "integrators_built": sim.stats["integrators_built"], "integrator_build_s": sim.stats["build_s"],
    }))


if __name__ == "__main__":
    main()

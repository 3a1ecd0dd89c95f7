"""The Chariot upshift schedule optimisation (``gearlib.systems.chariot.optimise``, IPOPT with
exact forward-sensitivity gradients): wall time, iterations and evaluations of one run."""
from __future__ import annotations

import time

from gearlib.systems.chariot.optimise import optimise as _optimise  # ImportError: case skipped


#: the benchmark's setting: the upshift, least clutch heat, on-coming clutch locked by 6.5 s,
#: 3 knots per clutch voltage, at most 8 IPOPT iterations (the whole suite stays ~20-25 min)
OBJECTIVE, DEADLINE, KNOTS, MAX_ITER = "energy", 6.5, 3, 8


def optimise(rec, name="upshift", objective=OBJECTIVE, deadline=DEADLINE, knots=KNOTS,
             max_iter=MAX_ITER, log=print):
    case = f"optimise_{name}_{objective}"
    lines = []

    def quiet(msg):
        lines.append(msg)

    t0 = time.perf_counter()
    try:
        s = _optimise(name, objective, deadline=deadline, knots=knots, max_iter=max_iter, log=quiet)
    except Exception as exc:  # noqa: BLE001  (reported, not hidden)
        rec.add(case, "wall_s", None, "s", note=f"FAILED: {type(exc).__name__}: {str(exc)[:200]}")
        log(f"[optimise] FAILED: {exc}")
        return rec
    wall = time.perf_counter() - t0
    log(f"[optimise] {case}: {s['iterations']} iterations, {s['evaluations']} evaluations, "
        f"{wall:.1f} s, {s['status']}")
    setting = (f"{knots} knots per clutch, max_iter {max_iter}"
               + (f", deadline {deadline:g} s" if deadline is not None else ""))
    rec.add(case, "wall_s", wall, "s", n=1, note=f"one IPOPT run ({setting})")
    rec.add(case, "iterations", int(s["iterations"]), "1", note=f"IPOPT status {s['status']}")
    rec.add(case, "evaluations", int(s["evaluations"]), "1",
            note="simulations with forward sensitivities (objective, constraints and gradients)")
    rec.add(case, "wall_per_evaluation_s", wall / max(1, s["evaluations"]), "s")
    rec.add(case, "objective_before", float(s["objective_before"]), "")
    rec.add(case, "objective_after", float(s["objective_after"]), "")
    rec.add(case, "success", bool(s["success"]), "bool")
    return rec

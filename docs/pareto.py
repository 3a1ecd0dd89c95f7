"""Trade-off of output torque smoothness against shift duration for the Chariot upshift
(docs/optimisation.md).

    python docs/pareto.py [--deadlines 4.4,4.8,5.2,5.6] [--max-iter 10] [--json FILE]

For each deadline the schedule (3 knots per clutch, starting from the paper's 1-s cross-ramp)
is optimised for smoothness, ``integral (T_out - T_L)^2 dt``, with the on-coming clutch locked
by the deadline
(``gearlib.systems.chariot.optimise``, IPOPT with exact forward-sensitivity gradients). Each
optimum is then re-simulated with the CLI's options, and its lock time, energy and output torque
smoothness are measured on that run. Writes ``docs/figures/pareto.png`` and prints a markdown
table.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
FIG = os.path.join(HERE, "figures")


def measure(schedule):
    """(lock time [s], clutch energy [J], torque-error integral [N^2 m^2 s], peak current [A])."""
    from gearlib.simulate import Simulator
    from gearlib.systems.chariot import SIM_OPTIONS, model, scenarios
    sim = Simulator(model.build(schedule=schedule), **SIM_OPTIONS)
    res = scenarios.run("upshift", sim)
    t = res.time
    lock = next(e.time for e in res.events if e.component == "clutch_high" and e.to_mode == 0)
    power = (res["clutch_low.tau"] * res["clutch_low.w_rel"]
             + res["clutch_high.tau"] * res["clutch_high.w_rel"])
    err = (res["shaft_c2L.tau"] + res["dyno.tau"]) ** 2

    def trapz(y):
        return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))

    return lock, trapz(power), trapz(err), float(np.max(res["motor_current_A"]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--deadlines", default="4.4,4.8,5.2,5.6")
    ap.add_argument("--max-iter", type=int, default=10)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    from gearlib.systems.chariot.optimise import initial_schedule, optimise
    rows = []
    base = initial_schedule("upshift", 3)
    rows.append(("paper 1-s ramp", None, *measure(base), None, None))
    for d in [float(s) for s in args.deadlines.split(",")]:
        s = optimise("upshift", "smoothness", deadline=d, knots=3, max_iter=args.max_iter, log=None)
        sched = {k: (v["times"], v["values"]) for k, v in s["knots"].items()}
        rows.append((f"smoothness, lock <= {d:g} s", d, *measure(sched), s["iterations"], s["status"]))
        print(f"deadline {d:g}: {rows[-1]}", file=sys.stderr, flush=True)
    print("| schedule | lock [s] | clutch heat [J] | torque error integral [N^2 m^2 s] "
          "| peak current [A] | IPOPT |")
    print("|---|---|---|---|---|---|")
    for name, _d, lock, e, err, imax, it, st in rows:
        ip = "" if it is None else f"{it} iterations, {st}"
        print(f"| {name} | {lock:.3f} | {e:.1f} | {err:.1f} | {imax:.2f} | {ip} |")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    opt = [r for r in rows if r[1] is not None]
    for a, k, lab in ((ax[0], 4, "integral (T_out - T_L)^2 [N^2 m^2 s]"), (ax[1], 3, "clutch heat [J]")):
        a.plot([r[2] for r in opt], [r[k] for r in opt], "o-", label="optimised for smoothness")
        a.plot([rows[0][2]], [rows[0][k]], "s", label="paper 1-s ramp")
        a.set_xlabel("lock time of the high clutch [s]")
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle("Chariot upshift: smoothness and clutch heat against shift duration", fontsize=10)
    fig.tight_layout()
    os.makedirs(FIG, exist_ok=True)
    fig.savefig(os.path.join(FIG, "pareto.png"), dpi=120)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The targets against a recorded run: ``python -m benchmarks.report [results.json]``.

Prints two markdown tables from ``benchmarks/results.json`` (or the file given): every record
that carries a target (median, spread over the repetitions, met or missed), and the context
figures docs/performance.md quotes next to them (wall times, IDAS steps, the IDAS / Python
split, the optimisation). It reads the file only; it measures nothing.
"""
from __future__ import annotations

import json
import os
import sys

from .harness import fmt

HERE = os.path.dirname(os.path.abspath(__file__))

#: (case prefix, metric) of the context table, in order; a missing record is skipped
CONTEXT = [
    ("chariot_", "wall_s"), ("chariot_", "wall_jit_s"), ("chariot_", "scipy_radau_wall_s"),
    ("chariot_", "scipy_bdf_wall_s"), ("chariot_", "speedup_vs_scipy_radau"),
    ("chariot_", "speedup_vs_scipy_bdf"), ("chariot_", "jit_speedup"),
    ("chariot_", "switches_gearlib"), ("chariot_", "idas_steps"), ("chariot_", "idas_share"),
    ("chariot_", "idas_us_per_step"), ("chariot_", "idas_share_jit"),
    ("chariot_", "ttfr_build_s"), ("chariot_", "ttfr_first_run_s"),
    ("chariot_", "ttfr_import_s"), ("chariot_", "ttfr_jit_cold_s"),
    ("chariot_", "ttfr_jit_cold_integrator_build_s"), ("chariot_", "ttfr_jit_warm_build_s"),
    ("chariot_", "ttfr_jit_warm_first_run_s"),
    ("sens_", "plain_s"), ("sens_", "forward5_x_plain"), ("sens_", "adjoint20_s"),
    ("sens_", "forward_vs_adjoint_max_rel_diff"),
    ("scaling_N", "states"), ("scaling_N", "build_s"), ("scaling_N", "sim_s"),
    ("scaling_N", "idas_steps"), ("scaling_N", "sim_us_per_step"),
    ("scaling", "exponent_flatten_s"), ("scaling", "exponent_simulator_s"),
    ("scaling", "exponent_modes_s"), ("scaling", "exponent_steps"),
    ("scaling", "exponent_us_per_step"),
    ("optimise_", "wall_s"), ("optimise_", "iterations"), ("optimise_", "evaluations"),
    ("optimise_", "wall_per_evaluation_s"), ("optimise_", "objective_before"),
    ("optimise_", "objective_after"), ("optimise_", "success"),
]


def _value(r):
    v = fmt(r["value"])
    sp = r.get("spread")
    if sp and r.get("n", 1) > 1:
        v += f" ({fmt(sp[0])} - {fmt(sp[1])}, n = {r['n']})"
    unit = r.get("unit", "")
    return v + (f" {unit}" if unit not in ("", "1", "bool") else "")


def targets(records):
    rows = ["| case | metric | target | measured: median (min - max, n) | met |",
            "|---|---|---|---|---|"]
    for r in records:
        if "target" not in r:
            continue
        met = {True: "yes", False: "**no**", None: "n/a"}[r["met"]]
        rows.append(f"| {r['case']} | {r['metric']} | {r['target']} | {_value(r)} | {met} |")
    return "\n".join(rows)


def context(records):
    rows = ["| case | metric | value | note |", "|---|---|---|---|"]
    for prefix, metric in CONTEXT:
        for r in records:
            if r["metric"] == metric and (r["case"] == prefix or r["case"].startswith(prefix)) \
                    and "target" not in r:
                note = r.get("note", "").replace("|", "/")
                rows.append(f"| {r['case']} | {metric} | {_value(r)} | {note} |")
    return "\n".join(rows)


def meta(records):
    return "\n".join(f"- {r['metric']}: {fmt(r['value'])}" for r in records if r["case"] == "meta")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    path = argv[0] if argv else os.path.join(HERE, "results.json")
    with open(path) as fh:
        records = json.load(fh)
    print("## Run\n\n" + meta(records) + "\n\n## Targets\n\n" + targets(records)
          + "\n\n## Context\n\n" + context(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())

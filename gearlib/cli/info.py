"""``gearlib list`` and ``gearlib params``: what can be run, and what can be set."""
from __future__ import annotations

import fnmatch
import json
import sys

from .common import add_command, add_system, system


def add_parser(sub):
    lst = add_command(sub, "list", "list the systems and their scenarios",
                      "The registered systems, each with its scenarios (--scenario NAME). A "
                      "model file runs as SYSTEM = path/to/model.py:FUNCTION (a function "
                      "returning a gearlib.Model) with --t-end.",
                      ["gearlib list"])
    lst.set_defaults(func=cmd_list)
    pa = add_command(sub, "params", "list a system's parameters: value, unit, source, settable?",
                     "Every parameter of the system: its value in its unit, what it is, where "
                     "the value comes from, and whether --set can change it (if not, why).",
                     ["gearlib params chariot", "gearlib params chariot --json > params.json",
                      "gearlib params my_model.py:build"])
    add_system(pa, scenario=False)
    pa.add_argument("--json", action="store_true", help="print the table as JSON")
    pa.set_defaults(func=cmd_params)


def cmd_list(args):
    from ..registry import systems
    for name, spec in sorted(systems().items()):
        print(f"{name}: {spec.description}")
        for sname, sc in spec.scenarios.items():
            mark = " (default)" if sname == spec.default_scenario else ""
            print(f"    --scenario {sname}{mark}: {sc.description}")
    return 0


def parameter_table(spec, model=None):
    """The rows of ``gearlib params``: name, value, unit, description, source, settable."""
    from ..flatten import FlatSystem
    flat = FlatSystem(model if model is not None else spec.build())
    rows = []
    for name, _, value, par in flat.free:
        fixed = next((why for pat, why in spec.fixed.items() if fnmatch.fnmatchcase(name, pat)),
                     None) or par.owner.unused_parameters().get(par.name) or \
            flat.unused_reason(name) or None
        rows.append({
            "name": name,
            "value": value,
            "unit": spec.units.get(name, par.spec.unit),
            "description": par.spec.description,
            "source": spec.sources.get(name, ""),
            "settable": fixed is None,
            "not_settable_because": fixed or "",
        })
    return rows, flat


def cmd_params(args):
    spec = system(args.system)
    rows, _ = parameter_table(spec)
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        print()
        return 0
    w = max(len(r["name"]) for r in rows) if rows else 4
    for r in rows:
        v = "(not set)" if r["value"] is None else f"{r['value']:.6g}"
        src = f"  [{r['source']}]" if r["source"] else ""
        fixed = "" if r["settable"] else f"  (not settable: {r['not_settable_because']})"
        print(f"{r['name']:<{w}}  {v:>12} {r['unit']:<10} {r['description']}{src}{fixed}")
    return 0

"""``gearlib sensitivity SYSTEM --of OUTPUT ... --wrt NAME[,NAME]``: exact derivatives of
outputs of a run with respect to parameters, through every mode switch.

Outputs: ``NAME@T`` (value at time T), ``int:NAME@A:B`` (integral over [A, B]),
``max:NAME@A:B`` / ``min:NAME@A:B``, ``cross:NAME@A:B=LEVEL`` / ``crosslast:...`` (time of the
first/last crossing of LEVEL), ``event:ELEMENT@A:B=MODE`` / ``eventlast:...`` (time of the
first/last switch of a clutch or brake into mode code MODE, e.g. ``event:clutch_high@3:8=0`` for
its lock). NAME is a signal or an expression of signals (``clutch.tau*clutch.w_rel``). At an
event time, ``NAME@T`` is the value just after the switch.
"""
from __future__ import annotations

import json

from ..errors import GearlibError, did_you_mean
from .common import (add_command, add_sets, add_simulation, add_system, check_output_file,
                     check_t_end, simulator_options, system)

EXAMPLES = [
    "gearlib sensitivity chariot --of output_speed_rpm@6.0 --wrt h_eff,kp",
    "gearlib sensitivity chariot --of 'event:clutch_high@3:8=0' --wrt h_eff --mode adjoint",
    "gearlib sensitivity chariot --of 'int:clutch_low.tau*clutch_low.w_rel@3:8' --wrt mu_k",
    "gearlib sensitivity my_model.py:build --t-end 2 --of J2.w@1.5 --wrt J2.J --json d.json",
]


def add_parser(sub):
    p = add_command(sub, "sensitivity",
                    "exact derivatives of outputs w.r.t. parameters, through the events",
                    __doc__.split("\n\n", 1)[1], EXAMPLES)
    add_system(p)
    p.add_argument("--of", action="append", required=True, metavar="OUTPUT",
                   help="an output (see above); repeatable")
    p.add_argument("--wrt", action="append", required=True, metavar="NAME[,NAME...]",
                   help="parameters ('gearlib params SYSTEM'); repeatable")
    add_sets(p)
    add_simulation(p, 1e-10, "integration tolerance (default 1e-10: derivatives through "
                             "stick-slip events are more sensitive to integration error than "
                             "the solution)")
    p.add_argument("--mode", choices=("forward", "adjoint"), default="forward",
                   help="forward: one tangent per parameter; adjoint: one reverse sweep per "
                        "output (through long stick-slip chatter it warns and uses forward mode)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    p.set_defaults(func=cmd_sensitivity)


def cmd_sensitivity(args):
    from ..sensitivity import parse
    from ..settings import parse_sets
    from ..simulate import Simulator
    spec = system(args.system)
    sc = spec.scenario(args.scenario)
    t_end = check_t_end(args, spec)
    if sc.sensitivity is None:
        raise GearlibError(f"system {spec.name!r} scenario {sc.name!r} has no sensitivity support")
    if args.json:
        check_output_file(args.json)
    outputs = [parse(o) for o in args.of]
    sim = Simulator(spec.build(), **simulator_options(spec, args))
    sets = parse_sets(args.set, sim.flat)
    wrt = [w.strip() for item in args.wrt for w in item.split(",") if w.strip()]
    for w in wrt:
        if w not in sim.flat.param_index:
            raise GearlibError(f"--wrt {w!r}: not a free parameter of {spec.name}"
                               + did_you_mean(w, sim.flat.param_index)
                               + f"; gearlib params {spec.name} lists them")
    result = sc.sensitivity(sim, outputs, wrt, sets, args.mode, t_end=t_end)
    doc = {"system": spec.name, "scenario": sc.name, "mode": args.mode,
           "rtol": simulator_options(spec, args).get("rtol"), "of": result}
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.json}")
    for name, r in result.items():
        print(f"{name} = {r['value']:.9g}")
        for w, d in r["d"].items():
            print(f"    d/d{w} = {d:.9g}")
    return 0

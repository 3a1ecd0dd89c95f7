"""``gearlib sensitivity SYSTEM --of OUTPUT ... --wrt NAME[,NAME]``: the command line of the
sensitivity analysis (registered by :func:`add_cli`)."""
from __future__ import annotations

import os

from ..errors import GearlibError, did_you_mean
from .functionals import parse


def add_cli(sub):
    """``gearlib sensitivity SYSTEM --of OUTPUT ... --wrt NAME[,NAME] --json FILE``."""
    p = sub.add_parser(
        "sensitivity", help="exact derivatives of outputs w.r.t. parameters, through the events",
        description="Outputs: NAME@T (value at time T), int:NAME@A:B (integral), max:/min:NAME@A:B, "
                    "cross:/crosslast:NAME@A:B=LEVEL (time of the first/last crossing), "
                    "event:/eventlast:ELEMENT@A:B=MODE (time of the first/last switch of a clutch "
                    "or brake into MODE, e.g. event:clutch_high@3:8=0 for its lock).")
    p.add_argument("system")
    p.add_argument("--scenario", default=None)
    p.add_argument("--of", action="append", required=True, metavar="OUTPUT")
    p.add_argument("--wrt", action="append", required=True, metavar="NAME[,NAME...]")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--mode", choices=("forward", "adjoint"), default="forward",
                   help="forward: one tangent per parameter; adjoint: one reverse sweep per "
                        "output (through long stick-slip chatter it warns and uses forward mode)")
    p.add_argument("--rtol", type=float, default=1e-10,
                   help="integration tolerance (default 1e-10: derivatives through stick-slip "
                        "events are more sensitive to integration error than the solution)")
    p.add_argument("--json", default=None, metavar="FILE")
    p.set_defaults(func=_cmd_sensitivity)


def _cmd_sensitivity(args):
    import json
    from ..registry import get
    from ..settings import parse_sets
    from ..simulate import Simulator
    spec = get(args.system)
    sc = spec.scenario(args.scenario)
    if sc.sensitivity is None:
        raise GearlibError(f"system {spec.name!r} scenario {sc.name!r} has no sensitivity support")
    opts = dict(spec.simulator_options)
    opts.update(rtol=args.rtol, atol=args.rtol * 1e-2)
    sim = Simulator(spec.build(), **opts)
    sets = parse_sets(args.set, sim.flat)
    wrt = [w.strip() for item in args.wrt for w in item.split(",") if w.strip()]
    for w in wrt:
        if w not in sim.flat.param_index:
            raise GearlibError(f"--wrt {w!r}: not a free parameter of {spec.name}"
                               + did_you_mean(w, sim.flat.param_index)
                               + f"; gearlib params {spec.name} lists them")
    if args.json:
        folder = os.path.dirname(os.path.abspath(args.json))
        if not (os.path.isdir(folder) and os.access(folder, os.W_OK)):
            raise GearlibError(f"--json {args.json}: the folder {folder} does not exist or is not "
                               f"writable; create it or choose another file")
    outputs = [parse(o) for o in args.of]
    result = sc.sensitivity(sim, outputs, wrt, sets, args.mode)
    doc = {"system": spec.name, "scenario": sc.name, "mode": args.mode, "rtol": args.rtol,
           "of": result}
    text = json.dumps(doc, indent=1)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
        print(f"wrote {args.json}")
    for name, r in result.items():
        print(f"{name} = {r['value']:.9g}")
        for w, d in r["d"].items():
            print(f"    d/d{w} = {d:.9g}")
    return 0

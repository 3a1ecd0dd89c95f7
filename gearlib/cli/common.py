"""What the subcommands share: the SYSTEM argument (a registered system or a model file), the
``--set``/``--scenario``/simulation options, and the output checks made before anything runs."""
from __future__ import annotations

import argparse
import importlib.util
import os

from ..errors import GearlibError, did_you_mean

#: the help text of the SYSTEM argument
SYSTEM_HELP = ("a system 'gearlib list' shows (e.g. chariot), or a model file "
               "path/to/model.py:FUNCTION whose FUNCTION() returns a gearlib.Model")


def add_command(sub, name, summary, description, examples):
    """A subparser whose --help ends with worked examples."""
    return sub.add_parser(name, help=summary, description=description,
                          epilog="examples:\n" + "\n".join(f"  {e}" for e in examples),
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def add_system(p, scenario=True):
    p.add_argument("system", metavar="SYSTEM", help=SYSTEM_HELP)
    if scenario:
        p.add_argument("--scenario", default=None, metavar="NAME",
                       help="a scenario of the system ('gearlib list'; default: its first)")


def add_sets(p):
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE[unit]",
                   help="set a parameter ('gearlib params SYSTEM' lists them) in its unit, or "
                        "in a unit given in brackets: --set J_L=96.06[ozf.in.s2]; repeatable")


def add_simulation(p, rtol_default=None, rtol_help=""):
    p.add_argument("--t-end", type=float, default=None, metavar="S",
                   help="end of the run [s] (default: the scenario's; required for a model file)")
    p.add_argument("--rtol", type=float, default=rtol_default, metavar="TOL",
                   help=rtol_help or "relative integration tolerance (default: the system's; "
                                     "absolute tolerance = rtol / 100)")


def simulator_options(spec, args):
    """The Simulator options of ``spec`` with ``--rtol`` applied (checked)."""
    opts = dict(spec.simulator_options)
    rtol = getattr(args, "rtol", None)
    if rtol is not None:
        if not 1e-14 <= rtol <= 1e-2:
            raise GearlibError(f"--rtol {rtol:g}: give a relative tolerance between 1e-14 and "
                               f"1e-2 (e.g. --rtol 1e-7)")
        opts.update(rtol=rtol, atol=rtol * 1e-2)
    return opts


def check_t_end(args, spec):
    t_end = getattr(args, "t_end", None)
    if t_end is not None and not (t_end > 0 and t_end < 1e9):
        raise GearlibError(f"--t-end {t_end:g}: give the end of the run in seconds, > 0")
    if t_end is None and spec.needs_t_end:
        raise GearlibError(f"{spec.name}: a model file has no scenario that sets the end of the "
                           f"run; give --t-end S (e.g. --t-end 2)")
    return t_end


def check_output_folder(out, what="--out"):
    """Raise a GearlibError unless the folder ``out`` exists or can be created, and can be
    written; creates nothing (a rejected command writes nothing)."""
    path = os.path.abspath(out)
    why = None
    if os.path.exists(path):
        if not os.path.isdir(path):
            why = "File exists"
        elif not os.access(path, os.W_OK | os.X_OK):
            why = "Permission denied"
    else:
        probe = os.path.dirname(path)
        while not os.path.exists(probe):
            probe = os.path.dirname(probe)
        if not os.path.isdir(probe):
            why = "Not a directory"
        elif not os.access(probe, os.W_OK | os.X_OK):
            why = "Permission denied"
    if why:
        raise GearlibError(f"cannot create the output directory '{out}': {why}; choose another "
                           f"{what} directory")


def check_output_file(path, what="--json"):
    folder = os.path.dirname(os.path.abspath(path))
    if not (os.path.isdir(folder) and os.access(folder, os.W_OK)):
        raise GearlibError(f"{what} {path}: the folder {folder} does not exist or is not "
                           f"writable; create it or choose another file")


def system(name):
    """The SystemSpec of a registered system, or of a model file ``path.py:FUNCTION``."""
    from ..registry import get
    if ".py:" in name or name.endswith(".py"):
        return model_file(name)
    return get(name)


def model_file(text):
    """A SystemSpec around the model function of ``path.py:FUNCTION``."""
    from ..component import Model
    from ..registry import SystemSpec
    path, _, func = text.rpartition(":") if ".py:" in text else (text, "", "")
    if not func:
        raise GearlibError(f"{text}: name the function that builds the model, "
                           f"e.g. {text}:build")
    if not os.path.isfile(path):
        raise GearlibError(f"model file {path}: no such file")
    module = _load_module(path)
    build = getattr(module, func, None)
    if not callable(build):
        names = [n for n in dir(module) if callable(getattr(module, n)) and not n.startswith("_")]
        raise GearlibError(f"model file {path} has no function {func!r}"
                           + did_you_mean(func, names))

    def checked_build():
        try:
            m = build()
        except GearlibError:
            raise
        except Exception as exc:  # noqa: BLE001 - the user's code: reported with its line
            raise GearlibError(f"model file {path}: {func}() failed{_line_in(exc, path)}: "
                               f"{type(exc).__name__}: {exc}") from None
        if not isinstance(m, Model):
            raise GearlibError(f"{text}: {func}() returned {type(m).__name__}, not a "
                               f"gearlib.Model; return the Model you built")
        return m
    return SystemSpec(name=f"{os.path.basename(path)}:{func}", description=f"model file {text}",
                      build=checked_build, scenarios={"run": _file_scenario()},
                      default_scenario="run", needs_t_end=True)


def _file_scenario():
    from ..registry import Scenario
    from ..sensitivity import plain_scenario_sensitivity

    from ..sensitivity import sensitivity

    def run(sim, params, t_end=None, tape=False, **_):
        return sim.run(t_end, params=params, tape=tape)

    def sens(sim, outputs, wrt, params, mode, t_end=None):
        return plain_scenario_sensitivity(t_end)(sim, outputs, wrt, params, mode)

    def derivatives(sim, res, outputs, wrt, mode):
        return sensitivity(sim, res, outputs, wrt, mode=mode)
    return Scenario("run", "simulate from the model's start values to --t-end", run,
                    sensitivity=sens, derivatives=derivatives)


def _load_module(path):
    spec = importlib.util.spec_from_file_location(
        "gearlib_model_" + os.path.splitext(os.path.basename(path))[0], path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except GearlibError:
        raise
    except SyntaxError as exc:
        raise GearlibError(f"model file {path}, line {exc.lineno}: {exc.msg}") from None
    except Exception as exc:  # noqa: BLE001 - the user's code: reported with its line
        raise GearlibError(f"model file {path}{_line_in(exc, path)}: {type(exc).__name__}: "
                           f"{exc}") from None
    return module


def _line_in(exc, path):
    """``", line N"`` of the innermost frame of ``exc``'s traceback in the file ``path``."""
    import traceback
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if os.path.abspath(f.filename) == os.path.abspath(path)]
    return f", line {frames[-1].lineno}" if frames else ""

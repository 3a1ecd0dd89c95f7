"""Registry of systems and scenarios for the command line.

A system module calls :func:`register` with a :class:`SystemSpec`; ``gearlib.systems`` imports all
system modules, so ``gearlib list`` sees them.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Callable

from .errors import GearlibError


@dataclass
class Scenario:
    """A named experiment on a system.

    ``run(sim, params)`` returns Results; ``columns(res)`` the ordered CSV columns {name: array}
    (default: all signals); ``figure(res, path)`` writes the PNG (default: a quick plot).
    """
    name: str
    description: str
    run: Callable
    columns: Callable = None
    figure: Callable = None
    #: ``sensitivity(sim, outputs, wrt, params, mode) -> {output: {"value", "d"}}`` (optional)
    sensitivity: Callable = None


@dataclass
class SystemSpec:
    """A buildable system: ``build()`` returns a Model; ``simulator(model)`` a Simulator."""
    name: str
    description: str
    build: Callable
    scenarios: dict = field(default_factory=dict)
    default_scenario: str = None
    simulator_options: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)  # parameter name -> unit, where the model lacks it
    sources: dict = field(default_factory=dict)  # parameter name -> source text
    #: fnmatch pattern -> why a scenario run cannot take ``--set`` of the names it matches
    fixed: dict = field(default_factory=dict)
    #: ``optimise(scenario, objective=, deadline=, knots=, max_iter=, sets=, out=) -> dict``
    optimise: Callable = None

    def scenario(self, name=None) -> Scenario:
        name = name or self.default_scenario or next(iter(self.scenarios), None)
        if name not in self.scenarios:
            raise GearlibError(f"system {self.name!r} has no scenario {name!r}; scenarios: "
                               f"{', '.join(self.scenarios) or '(none)'}")
        return self.scenarios[name]


_SYSTEMS: dict = {}
_LOADED = False


def register(spec: SystemSpec):
    _SYSTEMS[spec.name] = spec
    return spec


def _load():
    global _LOADED
    if not _LOADED:
        _LOADED = True
        importlib.import_module("gearlib.systems")


def systems() -> dict:
    _load()
    return dict(_SYSTEMS)


def get(name) -> SystemSpec:
    _load()
    if name not in _SYSTEMS:
        import difflib
        close = difflib.get_close_matches(name, list(_SYSTEMS), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise GearlibError(f"unknown system {name!r}{hint} (gearlib list shows the systems)")
    return _SYSTEMS[name]

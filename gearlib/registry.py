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

    ``run(sim, params, t_end=None, tape=False, **extra)`` returns Results (``t_end``: the end
    of the run, None for the scenario's own; ``tape``: recorded for sensitivities);
    ``columns(res)`` the names of the CSV's columns, in order (signals of ``res``; default: all
    of them); ``figure(res, path)`` writes the PNG (default: a quick plot).
    """
    name: str
    description: str
    run: Callable
    columns: Callable = None
    figure: Callable = None
    #: ``sensitivity(sim, outputs, wrt, params, mode, t_end=None) -> {output: {"value", "d"}}``
    #: (optional)
    sensitivity: Callable = None
    #: ``derivatives(sim, res, functionals, wrt, mode) -> {label: {"value", "d"}}`` of a run
    #: made with ``tape=True`` (optional; what ``gearlib sweep --gradients`` uses)
    derivatives: Callable = None


@dataclass(frozen=True)
class Metric:
    """A named result of a scenario run. ``spec``: the functional it is (the grammar of
    :func:`gearlib.sensitivity.parse`, ``{t_end}`` standing for the run's end), which gives it
    exact derivatives; None: computed from the samples by ``SystemSpec.metric_values``."""
    description: str
    unit: str
    spec: str = None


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
    #: the objectives ``optimise`` takes: name -> "description [unit]"
    objectives: dict = field(default_factory=dict)
    #: ``calibrate(params=, targets=, max_iter=, sets=, log=) -> report dict`` (optional)
    calibrate: Callable = None
    #: its scenarios do not end by themselves: ``--t-end`` is required (a model file)
    needs_t_end: bool = False
    #: named metrics of a run (``gearlib sweep --metric NAME``): name -> :class:`Metric`
    metrics: dict = field(default_factory=dict)
    #: ``metric_values(res, scenario_name) -> {name: value or None}`` of the metrics without spec
    metric_values: Callable = None

    def scenario(self, name=None) -> Scenario:
        name = name or self.default_scenario or next(iter(self.scenarios), None)
        if name not in self.scenarios:
            from .errors import did_you_mean
            raise GearlibError(f"system {self.name!r} has no scenario {name!r}"
                               + did_you_mean(name, self.scenarios) + "; scenarios: "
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
        from .errors import did_you_mean
        raise GearlibError(f"unknown system {name!r}" + did_you_mean(name, _SYSTEMS)
                           + " ('gearlib list' shows the systems; a model file is given as "
                             "path/to/model.py:FUNCTION)")
    return _SYSTEMS[name]

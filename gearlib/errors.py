"""Exceptions raised by gearlib.

Every error names the component, port, parameter or variable concerned and says what is wrong.
"""
from __future__ import annotations

import difflib


def did_you_mean(name, candidates) -> str:
    """``"; did you mean a, b?"`` with up to three names of ``candidates`` close to ``name``
    (an empty string where none is close): the end of a message about a misspelt name."""
    close = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=3)
    return f"; did you mean {', '.join(close)}?" if close else ""


class GearlibError(Exception):
    """Base class of all gearlib errors."""


class ModelError(GearlibError):
    """A model is not well formed (naming, declarations, connections)."""


class ParameterError(ModelError):
    """A parameter value is missing, of the wrong kind or outside its physical range."""


class ConnectorError(ModelError):
    """Two connectors that cannot be connected, or a connector that must be connected is open."""


class StructureError(ModelError):
    """The flattened equation system is over- or under-determined, or structurally singular."""


class SimulationError(GearlibError):
    """The integration failed.

    ``result`` holds the results computed up to the failure (a :class:`gearlib.Results`),
    ``time`` the last good time, ``mode`` the mode active then and ``state`` the last good state
    as a ``{name: value}`` dict.
    """

    def __init__(self, message, *, time=None, mode=None, state=None, result=None):
        super().__init__(message)
        self.time = time
        self.mode = mode
        self.state = state
        self.result = result


class EventBudgetError(SimulationError):
    """More mode switches than the event budget allows (chatter or Zeno behaviour)."""


__all__ = [
    "GearlibError",
    "ModelError",
    "ParameterError",
    "ConnectorError",
    "StructureError",
    "SimulationError",
    "EventBudgetError",
]

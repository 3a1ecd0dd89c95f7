"""gearlib: acausal, Modelica-style drivetrain modelling on CasADi.

Components declare ports, parameters, variables and equations; a model connects them; the
flattener reduces the equations per clutch mode; an event loop over IDAS integrators simulates the
stick-slip hybrid system. See README.md.
"""
from .errors import (ConnectorError, EventBudgetError, GearlibError, ModelError, ParameterError,
                     SimulationError, StructureError)
from .symbolic import (Option, Parameter, Variable, der, piecewise, segment_time, time)
from .connectors import (Flange, HeatPort, Pin, RealInput, RealOutput, Support, TransFlange,
                         TransSupport)
from .component import Component, Hold, Invariant, Mode, ModeSet, Model, Periodic, Pinned
from .units import Q, Quantity, convert
from .flatten import FlatSystem
from .simulate import Simulator, simulate
from .results import Results, Event



def sweep(system, **options):
    """Many runs of ``system`` over a design, as a pandas DataFrame:
    :func:`gearlib.sweeps.sweep` (imported on first use: it needs the ``sweep`` extra)."""
    from .sweeps import sweep as run
    return run(system, **options)


__version__ = "0.1.0"

__all__ = [
    "Component", "Model", "Parameter", "Variable", "Option", "der", "time", "segment_time",
    "piecewise", "Flange", "Support", "TransFlange", "TransSupport", "Pin", "HeatPort",
    "RealInput", "RealOutput", "Hold", "Invariant", "Mode", "ModeSet", "Periodic", "Pinned", "Q",
    "Quantity", "convert",
    "FlatSystem", "Simulator", "simulate", "Results", "Event", "GearlibError", "ModelError",
    "ParameterError", "ConnectorError", "StructureError", "SimulationError", "EventBudgetError", "sweep",
]

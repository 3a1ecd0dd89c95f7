"""Mathematical signal blocks (Modelica.Blocks.Math and Logical.Switch): Division, Abs, Sign,
Max, Min, Switch.

``Division`` is smooth where defined. ``Abs``, ``Sign``, ``Max``, ``Min`` and ``Switch`` have a
kink or a jump where a signal crosses a threshold at an instant that depends on the state; each
is a component with two discrete modes (codes ``1``: the switching function ``g >= 0``, ``-1``:
``g <= 0``), one equation per mode and the invariant of its side. The simulator locates the
crossing ``g = 0`` as a state event (to ``event_tol`` times the invariant's ``nominal``) and
switches the mode there, so no integration step straddles the kink or jump and nothing is
smoothed. The mode is recorded as ``name.mode``.

``nominal`` (an option, default 1) is the size of the compared signals in normal operation; the
event tolerance scales with it.
"""
from __future__ import annotations

import casadi as ca

from gearlib import Component, Invariant, Mode, ModeSet, Option, RealInput, RealOutput
from gearlib.components.blocks import Parameter

__all__ = ["ABOVE", "BELOW", "Division", "SwitchingBlock", "Abs", "Sign", "Max", "Min", "Switch"]

#: mode codes: the switching function is >= 0 (ABOVE) or <= 0 (BELOW)
ABOVE, BELOW = 1, -1


def _positive_nominal(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
        return "must be a positive number (the size of the compared signals)"
    return None


class Division(Component):
    """``y = u1 / u2`` (MSL ``Math.Division``).

    There is no guard at ``u2 = 0``, as in MSL: a divisor that reaches zero makes ``y``
    infinite and the integration stops with a SimulationError at that instant. Keep ``u2``
    away from zero (e.g. a speed plus a positive floor) or model the zero crossing explicitly.


    Ports:
        - `u1` (RealInput, 1): dividend; must be connected.
        - `u2` (RealInput, 1): divisor (must not reach zero); must be connected.
        - `y` (RealOutput, 1): quotient u1 / u2.
    """

    u1 = RealInput("1", "dividend")
    u2 = RealInput("1", "divisor (must not reach zero)")
    y = RealOutput("1", "quotient u1 / u2")

    def equations(self):
        return [self.y == self.u1 / self.u2]


class SwitchingBlock(Component):
    """Shared part of the two-mode blocks: ``g`` the switching function, ``above`` and ``below``
    the output in the modes ``g >= 0`` and ``g <= 0`` (see the module docstring).

    Parameters:
        nominal: Size of the compared signals (scales the event tolerance). Build-time option;
            default `1.0`.

    Ports:
        - `y` (RealOutput, 1): output.

    Modes:
        - `1` above: `g >= 0`, `y = above`.
        - `-1` below: `g <= 0`, `y = below`.
    """

    nominal = Option(1.0, "size of the compared signals (scales the event tolerance)",
                     check=_positive_nominal)
    y = RealOutput("1", "output")
    label = "g"

    def switching(self):
        """``(g, above, below)``."""
        raise NotImplementedError

    def modes(self):
        g, above, below = self.switching()
        nom = float(self.nominal)
        return ModeSet({
            ABOVE: Mode("above", [self.y == above], [Invariant(g, f"{self.label} >= 0", nom)],
                        [BELOW]),
            BELOW: Mode("below", [self.y == below], [Invariant(-g, f"{self.label} <= 0", nom)],
                        [ABOVE]),
        })


class Abs(SwitchingBlock):
    """``y = |u|`` (MSL ``Math.Abs``): ``y = u`` in mode 1 (``u >= 0``), ``y = -u`` in mode -1;
    the kink at ``u = 0`` is a state event.

    Parameters:
        nominal: Size of the compared signals (scales the event tolerance). Build-time option;
            default `1.0`.

    Ports:
        - `y` (RealOutput, 1): output.
        - `u` (RealInput, 1): input; must be connected.

    Modes:
        - `1`: `u >= 0`, `y = u`.
        - `-1`: `u <= 0`, `y = -u`.
    """

    u = RealInput("1", "input")
    label = "u"

    def switching(self):
        return self.u, self.u, -self.u


class Sign(SwitchingBlock):
    """``y = sign(u)`` (MSL ``Math.Sign``): ``1`` in mode 1 (``u >= 0``), ``-1`` in mode -1; the
    jump at ``u = 0`` is a state event. Unlike MSL's ``sign(0) = 0``, an input resting at exactly
    0 keeps the sign of the mode it is in (a value at one instant only, for a crossing).

    Parameters:
        nominal: Size of the compared signals (scales the event tolerance). Build-time option;
            default `1.0`.

    Ports:
        - `y` (RealOutput, 1): output.
        - `u` (RealInput, 1): input; must be connected.

    Modes:
        - `1`: `u >= 0`, `y = 1`.
        - `-1`: `u <= 0`, `y = -1`.
    """

    u = RealInput("1", "input")
    label = "u"

    def switching(self):
        return self.u, ca.SX(1), ca.SX(-1)


class Max(SwitchingBlock):
    """``y = max(u1, u2)`` (MSL ``Math.Max``): ``y = u1`` in mode 1 (``u1 - u2 >= 0``), ``y = u2``
    in mode -1; the kink where the inputs cross is a state event.

    Parameters:
        nominal: Size of the compared signals (scales the event tolerance). Build-time option;
            default `1.0`.

    Ports:
        - `y` (RealOutput, 1): output.
        - `u1` (RealInput, 1): first input; must be connected.
        - `u2` (RealInput, 1): second input; must be connected.

    Modes:
        - `1`: `u1 - u2 >= 0`, `y = u1`.
        - `-1`: `u1 - u2 <= 0`, `y = u2`.
    """

    u1 = RealInput("1", "first input")
    u2 = RealInput("1", "second input")
    label = "u1 - u2"

    def switching(self):
        return self.u1 - self.u2, self.u1, self.u2


class Min(SwitchingBlock):
    """``y = min(u1, u2)`` (MSL ``Math.Min``): ``y = u1`` in mode 1 (``u2 - u1 >= 0``), ``y = u2``
    in mode -1; the kink where the inputs cross is a state event.

    Parameters:
        nominal: Size of the compared signals (scales the event tolerance). Build-time option;
            default `1.0`.

    Ports:
        - `y` (RealOutput, 1): output.
        - `u1` (RealInput, 1): first input; must be connected.
        - `u2` (RealInput, 1): second input; must be connected.

    Modes:
        - `1`: `u2 - u1 >= 0`, `y = u1`.
        - `-1`: `u2 - u1 <= 0`, `y = u2`.
    """

    u1 = RealInput("1", "first input")
    u2 = RealInput("1", "second input")
    label = "u2 - u1"

    def switching(self):
        return self.u2 - self.u1, self.u1, self.u2


class Switch(SwitchingBlock):
    """``y = u1`` where ``u2 >= threshold``, else ``u3`` (MSL ``Logical.Switch`` with the Boolean
    control ``u2 >= threshold`` of a real signal, as MSL's ``Logical.GreaterEqualThreshold``
    feeding it). Mode 1: ``u2 - threshold >= 0``, ``y = u1``; mode -1: ``y = u3``. The jump of
    ``y`` (where ``u1 != u3``) at the crossing of the threshold is a state event.

    Parameters:
        threshold: Control threshold [unit of u2]. Unit `1`; default `0.0`.
        nominal: Size of the compared signals (scales the event tolerance). Build-time option;
            default `1.0`.

    Ports:
        - `y` (RealOutput, 1): output.
        - `u1` (RealInput, 1): output where u2 >= threshold; must be connected.
        - `u2` (RealInput, 1): control signal; must be connected.
        - `u3` (RealInput, 1): output where u2 < threshold; must be connected.

    Modes:
        - `1`: `u2 - threshold >= 0`, `y = u1`.
        - `-1`: `u2 - threshold <= 0`, `y = u3`.
    """

    threshold = Parameter(0.0, "1", "control threshold [unit of u2]")
    u1 = RealInput("1", "output where u2 >= threshold")
    u2 = RealInput("1", "control signal")
    u3 = RealInput("1", "output where u2 < threshold")
    label = "u2 - threshold"

    def switching(self):
        return self.u2 - self.threshold, self.u1, self.u3

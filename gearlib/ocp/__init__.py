"""Optimal control on a known mode sequence: direct collocation of gearlib's per-mode DAEs.

A shift has a known sequence of mode combinations (the upshift: low clutch stuck, both slipping,
high clutch stuck). Each phase is the smooth reduced DAE of its combination (:mod:`gearlib.modes`)
over a free duration; the phases meet where an element switches, with the state carried across
through the model's variables (a lock drops a state, its held value is captured) and the
switching element's invariant at zero (a lock: its slip; a breakaway: its capacity margin; an
engagement: its normal force). Every invariant of a phase's mode is a path constraint
(``g >= 0``: stiction, the sign of a slip). Controls are model parameters made time-varying
(e.g. the ``k`` of a :class:`~gearlib.components.blocks.Constant` feeding a clutch), piecewise
linear between the mesh points; they must enter the mode DAEs without being differentiated.

:mod:`.collocation` (Radau IIA coefficients), :mod:`.transcription` (one phase and the junction
between two), :mod:`.problem` (:class:`MultiPhaseProblem`: decisions, objective, constraints,
IPOPT with exact Hessians, the result and its re-simulation by the hybrid engine).
"""
from .problem import MultiPhaseProblem, OcpResult

__all__ = ["MultiPhaseProblem", "OcpResult"]

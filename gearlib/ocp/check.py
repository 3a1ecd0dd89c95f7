"""An optimal-control result checked by the hybrid engine: the model rebuilt with the optimal
control profiles, simulated, and its mode sequence, phase ends and objective compared with the
optimum's."""
from __future__ import annotations

from dataclasses import dataclass

from ..simulate import Simulator


@dataclass
class Resimulation:
    """The hybrid engine's run of an optimum: ``modes`` (the sequence of mode combinations),
    ``phase_ends`` [s], ``objective`` and their agreement with the optimum (``objective_error``
    relative, ``same_modes``); ``results``: the run."""
    modes: list
    phase_ends: list
    objective: float
    objective_error: float
    same_modes: bool
    max_phase_end_error: float
    results: object


def resimulate(problem, result, rebuild, t_end, *, simulate=None, **sim_options):
    """Simulate ``rebuild(result.profiles)`` (a Model whose controls follow the profiles, e.g.
    as :class:`~gearlib.components.blocks.TimeTable` blocks) to ``t_end``; ``simulate(sim)``
    runs it when the start needs more than the model's start values (a steady state), with
    ``tape=True``. Returns :class:`Resimulation`."""
    from ..sensitivity import Sensitivity, integral
    sim = Simulator(rebuild(result.profiles), **sim_options)
    res = simulate(sim) if simulate is not None else sim.run(t_end, tape=True)
    segs = res.tape.segments
    modes, ends = [], []
    for s in segs:
        d = sim.modes.describe(s.combo)
        if modes and modes[-1] == d:
            ends[-1] = s.t1
        else:
            modes.append(d)
            ends.append(s.t1)
    f = integral(problem.integrand, float(res.time[0]), float(res.time[-1]), label="objective")
    value = Sensitivity(sim, res, [f], []).run("values")["objective"]["value"]
    same = modes == result.phase_modes
    err = max((abs(a - b) for a, b in zip(ends, result.phase_ends, strict=True)), default=0.0) \
        if same else float("inf")
    rel = abs(value - result.objective) / max(abs(result.objective), 1e-300)
    return Resimulation(modes, ends, float(value), float(rel), same, float(err), res)

"""The energy audit of a run (``Simulator(energy=True)``), shared by the tests."""
import numpy as np


def audit(res):
    """``(largest |E - E0 - (S - D)|, throughput max|E| + max|S| + max|D|)`` of the stored,
    supplied and dissipated energies ``energy.stored/supplied/dissipated``."""
    E, S, D = res["energy.stored"], res["energy.supplied"], res["energy.dissipated"]
    scale = np.max(np.abs(E)) + np.max(np.abs(S)) + np.max(np.abs(D))
    return np.max(np.abs(E - E[0] - (S - D))), scale

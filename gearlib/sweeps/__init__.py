"""Parameter sweeps, Monte Carlo and global sensitivity: many runs of one system, on this
machine or on Dask distributed, collected in one table.

The package, in the order data flows: :mod:`.design` (inputs and design points),
:mod:`.metrics` (what each run measures), :mod:`.study` (a worker's runs), :mod:`.execute`
(in this process or on Dask), :mod:`.store` (the sweep's folder, resumable),
:mod:`.progress`, :mod:`.figures` (figures, Sobol indices, derivative-based measures) and
:mod:`.api` (:func:`sweep`); the command line is :mod:`gearlib.cli.sweep`.
"""
from __future__ import annotations

from .api import sweep

__all__ = ["sweep"]

"""A run's solution samples, and its signals evaluated from them when they are asked for.

The recorder keeps raw solution blocks ``(combo, T, X, Z, c, ts)`` in time order (mode, times,
states with the energy integrals, algebraic unknowns, constants, segment time). A signal is a
column of what the mode's output function gives for them; :class:`Samples` evaluates any set of
columns over any range of rows, a mode and a bounded number of rows at a time, so that neither a
long horizon nor many signals need the whole matrix in memory.
"""
from __future__ import annotations

import numpy as np

#: rows evaluated at a time (bounds the temporaries of a column or a CSV chunk)
CHUNK_ROWS = 65536


class Samples:
    """Solution blocks and the evaluation of signal columns at their samples.

    ``evaluate(combo, cols, items)`` returns the values of the columns ``cols`` (indices) at the
    samples of ``items`` (a list of ``(T, X, Z, c, ts)`` slices of one mode), stacked in order, as
    a ``(samples, len(cols))`` array."""

    def __init__(self, blocks, evaluate, n_elements):
        self.blocks = list(blocks)
        self.evaluate = evaluate
        lengths = np.array([len(b[1]) for b in self.blocks], dtype=np.int64)
        self.starts = np.concatenate([[0], np.cumsum(lengths)])
        self.n = int(self.starts[-1])
        self.time = (np.concatenate([b[1] for b in self.blocks]) if self.blocks
                     else np.zeros(0))
        self.modes = np.zeros((self.n, n_elements), dtype=np.int8)
        for (combo, *_), k0, k1 in zip(self.blocks, self.starts[:-1], self.starts[1:], strict=True):
            if combo:
                self.modes[k0:k1] = combo

    def rows(self, k0, k1, cols):
        """Columns ``cols`` at rows ``k0 <= k < k1``: a ``(k1 - k0, len(cols))`` array."""
        out = np.empty((max(k1 - k0, 0), len(cols)))
        for r0 in range(k0, k1, CHUNK_ROWS):
            r1 = min(k1, r0 + CHUNK_ROWS)
            self._chunk(r0, r1, cols, out[r0 - k0:r1 - k0])
        return out

    def _chunk(self, k0, k1, cols, out):
        groups = {}  # combo -> (rows in out, pieces)
        b0 = int(np.searchsorted(self.starts, k0, side="right")) - 1
        for b in range(max(b0, 0), len(self.blocks)):
            s0 = int(self.starts[b])
            if s0 >= k1:
                break
            combo, T, X, Z, c, ts = self.blocks[b]
            i0, i1 = max(k0 - s0, 0), min(k1 - s0, len(T))
            rows, pieces = groups.setdefault(combo, ([], []))
            rows.append(np.arange(s0 + i0 - k0, s0 + i1 - k0))
            pieces.append((T[i0:i1], X[:, i0:i1], Z[:, i0:i1], c, ts))
        for combo, (rows, pieces) in groups.items():
            out[np.concatenate(rows)] = self.evaluate(combo, cols, pieces)

"""Fast numeric evaluation of CasADi Functions into preallocated numpy arrays.

Calling a CasADi Function from Python converts every input and output through ``DM`` element
by element, which dominates the cost of the simulator's per-chunk bookkeeping (tens of
microseconds per call, milliseconds for the mapped output functions). ``FastFunction`` binds
numpy buffers once (CasADi's ``Function.buffer``) and evaluates in place.
"""
from __future__ import annotations

import numpy as np


class FastFunction:
    """``f`` with numpy buffers: ``outs = ff(*args)`` returns views of the output buffers
    (shaped like the outputs; valid until the next call, copy them to keep them)."""

    def __init__(self, f):
        self.f = f
        self.shapes_in = [f.sparsity_in(i).shape for i in range(f.n_in())]
        self.shapes_out = [f.sparsity_out(i).shape for i in range(f.n_out())]
        dense = all(f.sparsity_in(i).is_dense() for i in range(f.n_in())) and \
            all(f.sparsity_out(i).is_dense() for i in range(f.n_out()))
        if not dense:
            raise ValueError(f"FastFunction needs dense inputs and outputs ({f.name()})")
        self.buf, self._ev = f.buffer()
        # CasADi stores column-major; a C-ordered (cols, rows) array has that memory layout
        self.ins = [np.zeros((c, r)) for r, c in self.shapes_in]
        self.outs = [np.zeros((c, r)) for r, c in self.shapes_out]
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a))

    def __call__(self, *args):
        return [o.T for o in self.raw(*args)]

    def raw(self, *args):
        """Evaluate; returns the output buffers as (columns, rows) C arrays (sample-major).
        Inputs without an argument (trailing ones left out, or None) keep their buffer's values:
        an integrator is called with x0, z0 and p only."""
        for a, (r, c), v in zip(self.ins, self.shapes_in, args, strict=False):
            if v is None or r * c == 0:
                continue
            v = np.asarray(v, dtype=float)
            if v.size == r * c:
                a[...] = v.reshape((r, c), order="F").T if v.ndim != 2 or v.shape != (r, c) else v.T
            elif v.size == r:  # one column, repeated for every mapped column
                a[...] = v.reshape(1, r)
            else:
                raise ValueError(f"{self.f.name()}: input of size {v.size}, expected {r}x{c}")
        self._ev()
        return self.outs

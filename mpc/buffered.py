"""CasADi functions called through ``casadi.Function.buffer`` with numpy arrays bound once.

Calling a ``casadi.Function`` with numpy arguments converts each argument to ``casadi.DM`` and
each result back (tens of microseconds apiece: more than a small daqp solve). A
:class:`BufferedFunction` binds one float64 array per input and output to the function's
buffer once; a call copies the arguments into the input arrays and triggers the evaluation.
Same function, same inputs: the same numbers, bit for bit."""

from __future__ import annotations

import casadi as ca
import numpy as np


class BufferedFunction:
    """``f`` evaluated on bound numpy arrays (through a dense wrapper if an input or output of
    ``f`` is sparse).

    ``__call__(*args)`` takes one array-like per input (a matrix in any layout: it is copied
    column-major, as CasADi stores it) and returns one new array per output, shaped as the
    output (``(n,)`` for a column vector). :meth:`stats` is the last call's solver stats."""

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self._bind()

    def _bind(self) -> None:
        f = self.f
        dense = all(f.sparsity_in(i).is_dense() for i in range(f.n_in())) and all(
            f.sparsity_out(i).is_dense() for i in range(f.n_out())
        )
        if dense:  # f itself (its stats are those of the solver it calls)
            self._dense = f
        else:  # a dense wrapper (its stats are the wrapper's)
            ins = [ca.MX.sym(f"i{i}", *f.sparsity_in(i).shape) for i in range(f.n_in())]
            outs = [ca.densify(o) for o in f.call(ins)]
            self._dense = ca.Function(f.name() + "_buffered", ins, outs)
        self._shapes_in = [f.sparsity_in(i).shape for i in range(f.n_in())]
        self._shapes_out = [
            (s[0],) if s[1] == 1 else s for s in (f.sparsity_out(i).shape for i in range(f.n_out()))
        ]
        self._in = [np.zeros(r * c) for r, c in self._shapes_in]
        self._out = [np.zeros(int(np.prod(s))) for s in self._shapes_out]
        self._buf, self._trigger = self._dense.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args) -> list[np.ndarray]:
        if len(args) != len(self._in):
            raise TypeError(f"{self.f.name()} takes {len(self._in)} arguments, got {len(args)}")
        for dst, a, (r, c) in zip(self._in, args, self._shapes_in, strict=True):
            a = np.asarray(a, dtype=float)
            if a.size != dst.size:
                raise ValueError(
                    f"{self.f.name()}: an argument of shape {a.shape} for an input of {(r, c)}"
                )
            dst[:] = a.ravel(order="F") if a.ndim > 1 else a.ravel()
        self._trigger()
        return [
            o.reshape(s, order="F").copy() for o, s in zip(self._out, self._shapes_out, strict=True)
        ]

    def stats(self) -> dict:
        """The stats of the last call (as ``casadi.Function.stats``; of ``f`` if it is dense)."""
        return self._buf.stats()

    def __getstate__(self) -> dict:
        return {"f": self.f}

    def __setstate__(self, state: dict) -> None:
        self.f = state["f"]
        self._bind()

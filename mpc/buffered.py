"""CasADi functions called through ``casadi.Function.buffer`` with numpy arrays bound once.

Calling a ``casadi.Function`` with numpy arguments converts each argument to ``casadi.DM`` and
each result back (tens of microseconds apiece: more than a small daqp solve). A
:class:`BufferedFunction` binds one float64 array per input and output to the function's
buffer once; a call copies the arguments into the input arrays and triggers the evaluation.
Same function, same inputs: the same numbers, bit for bit. Inputs that do not change (a QP's
matrices) are bound once with :meth:`BufferedFunction.fix`. With ``compile=True`` the function
runs as compiled C (:func:`mpc.compiled.compiled`) where a compiler is at hand."""

from __future__ import annotations

import casadi as ca
import numpy as np


class BufferedFunction:
    """``f`` evaluated on bound numpy arrays (through a dense wrapper if an input or output of
    ``f`` is sparse).

    ``__call__(*args)`` takes one array-like per input not fixed (a matrix in any layout: it is
    copied column-major, as CasADi stores it) and returns one new array per output, shaped as
    the output (``(n,)`` for a column vector). :meth:`stats` is the last call's solver stats
    (of a compiled function: ``success``, from its return code)."""

    def __init__(self, f: ca.Function, compile: bool = False) -> None:
        self.f = f
        self.compile = bool(compile)
        self._fixed: dict[int, np.ndarray] = {}
        self._bind()

    def fix(self, i: int, value) -> BufferedFunction:
        """Bind input ``i`` to ``value`` for every later call (it is left out of the call's
        arguments)."""
        a = np.asarray(value, dtype=float)
        dst = self._in[i]
        if a.size != dst.size:
            raise ValueError(f"{self.f.name()}: input {i} takes {dst.size} values, got {a.size}")
        dst[:] = a.ravel(order="F") if a.ndim > 1 else a.ravel()
        self._fixed[i] = dst.copy()
        self._free = [j for j in range(len(self._in)) if j not in self._fixed]
        return self

    def warm(self) -> None:
        """One evaluation on the bound inputs (its result is discarded): the first call's
        one-off costs (memory checkout, lazy set-up) are paid here, not in a control step."""
        self._trigger()

    def _bind(self) -> None:
        from .compiled import compiled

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
        self.is_compiled = False
        if self.compile:
            run = compiled(self._dense)
            self.is_compiled = run is not self._dense
            self._dense = run
        self._shapes_in = [f.sparsity_in(i).shape for i in range(f.n_in())]
        self._shapes_out = [
            (s[0],) if s[1] == 1 else s for s in (f.sparsity_out(i).shape for i in range(f.n_out()))
        ]
        self._in = [np.zeros(r * c) for r, c in self._shapes_in]
        self._matrix = [r > 1 and c > 1 for r, c in self._shapes_in]
        self._fast = [(r, c) if r > 1 and c > 1 else (r * c,) for r, c in self._shapes_in]
        self._views = [a.reshape(c, r) for a, (r, c) in zip(self._in, self._shapes_in, strict=True)]
        self._matrix_out = [len(s) > 1 for s in self._shapes_out]
        self._out = [np.zeros(int(np.prod(s))) for s in self._shapes_out]
        #: writable views of the bound inputs, shaped as the inputs (a matrix's view is
        #: column-major over its buffer: ``ins[i][...] = M`` stores ``M``), and of the outputs
        #: (overwritten by the next call): for callers that fill and read them in place
        self.ins = [
            a.reshape(c, r).T if r > 1 and c > 1 else a
            for a, (r, c) in zip(self._in, self._shapes_in, strict=True)
        ]
        self.outs = [
            o.reshape(s, order="F") if m else o
            for o, s, m in zip(self._out, self._shapes_out, self._matrix_out, strict=True)
        ]
        self._buf, self._trigger = self._dense.buffer()
        #: one evaluation on the bound inputs (:attr:`ins`), results in :attr:`outs`
        self.run = self._trigger
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))
        for i, a in self._fixed.items():
            self._in[i][:] = a
        self._free = [j for j in range(len(self._in)) if j not in self._fixed]

    def __call__(self, *args) -> list[np.ndarray]:
        if len(args) != len(self._free):
            raise TypeError(f"{self.f.name()} takes {len(self._free)} arguments, got {len(args)}")
        for j, a in zip(self._free, args, strict=True):
            if type(a) is np.ndarray and a.shape == self._fast[j]:  # the common case
                if self._matrix[j]:
                    self._views[j][...] = a.T  # column-major
                else:
                    self._in[j][:] = a
                continue
            if type(a) is float and self._fast[j] == (1,):
                self._in[j][0] = a
                continue
            dst = self._in[j]
            if np.size(a) != dst.size:
                raise ValueError(
                    f"{self.f.name()}: an argument of shape {np.shape(a)} for an input of "
                    f"{self._shapes_in[j]}"
                )
            if self._matrix[j]:
                dst[:] = np.asarray(a, dtype=float).ravel(order="F")
            else:
                dst[:] = np.ravel(a)
        self._trigger()
        return [
            o.reshape(s, order="F").copy() if m else o.copy()
            for o, s, m in zip(self._out, self._shapes_out, self._matrix_out, strict=True)
        ]

    def stats(self) -> dict:
        """The stats of the last call (as ``casadi.Function.stats``; of ``f`` if it is dense;
        of a compiled function: ``success`` and ``return_status`` from its return code)."""
        if self.is_compiled:
            ok = self._buf.ret() == 0
            return {"success": ok, "return_status": "success" if ok else "failed (compiled)"}
        return self._buf.stats()

    def __getstate__(self) -> dict:
        return {"f": self.f, "compile": self.compile, "fixed": self._fixed}

    def __setstate__(self, state: dict) -> None:
        self.f = state["f"]
        self.compile = state.get("compile", False)
        self._fixed = state.get("fixed", {})
        self._bind()

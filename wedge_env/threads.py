"""Keep numpy's and scipy's bundled OpenBLAS single-threaded while the envs run.

The envs make many small BLAS/LAPACK calls: the vector env's step product is a
``(rows, 8) @ (8, N)`` matrix product, the batched discretisation at reset calls
``scipy.linalg.expm`` on 8x8 matrices. When OpenBLAS worker threads compete with other
processes on a loaded 2-core machine, each of these calls waits for its threads to be
scheduled: measured here, ``(43, 8) @ (8, 4096)`` took 7.2 ms with threads and 0.14 ms with
one, and the first single env ran at 6e3 instead of 9e4 steps/s. The envs therefore set both
libraries to one thread at construction. This is a process-wide setting (it also applies to
the user's own numpy and scipy calls); pass ``blas_threads=None`` to the env to leave it alone,
or another count. torch and CasADi use their own BLAS and are not touched.
"""

from __future__ import annotations

import ctypes
import glob
import os

#: (package, library file pattern in ``<package>.libs``, setter names to try)
_LIBS = (
    ("numpy", "libscipy_openblas64_*", ("scipy_openblas_set_num_threads64_",)),
    ("scipy", "libscipy_openblas-*", ("scipy_openblas_set_num_threads",)),
)


def limit_blas_threads(n: int = 1) -> list[str]:
    """Set numpy's and scipy's bundled OpenBLAS to ``n`` threads; returns the libraries set
    (empty where they use another BLAS, e.g. conda's MKL)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"blas_threads must be a positive int or None, got {n!r}")
    done = []
    for package, pattern, setters in _LIBS:
        mod = __import__(package)
        libs = os.path.join(os.path.dirname(mod.__file__), os.pardir, f"{package}.libs")
        for path in sorted(glob.glob(os.path.join(libs, pattern))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for name in setters:
                setter = getattr(lib, name, None)
                if setter is not None:
                    setter(int(n))
                    done.append(os.path.basename(path))
                    break
    return done


#: the name the envs used first (scipy only at the time); both libraries now
limit_scipy_blas_threads = limit_blas_threads

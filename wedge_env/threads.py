"""Keep scipy's bundled OpenBLAS single-threaded while the envs run.

The exact integrator calls ``scipy.linalg.expm`` on 8x8 matrices whenever a mode switch falls
inside a step. With OpenBLAS worker threads, each of these tiny LAPACK calls costs about 3 ms
instead of 20 us on a loaded 2-core machine (measured here: single env 6e3 instead of 9e4
steps/s). The envs therefore set scipy's OpenBLAS to one thread at construction (a process-wide
setting; pass ``blas_threads=None`` to the env to leave it alone). numpy's own OpenBLAS (the
batched step products) is not touched.
"""

from __future__ import annotations

import ctypes
import glob
import os


def limit_scipy_blas_threads(n: int = 1) -> bool:
    """Set scipy's bundled OpenBLAS to ``n`` threads; False if there is none (other BLAS)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"blas_threads must be a positive int or None, got {n!r}")
    import scipy

    libs = os.path.join(os.path.dirname(scipy.__file__), os.pardir, "scipy.libs")
    for path in sorted(glob.glob(os.path.join(libs, "libscipy_openblas*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        setter = getattr(lib, "scipy_openblas_set_num_threads", None)
        if setter is not None:
            setter(int(n))
            return True
    return False

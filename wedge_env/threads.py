"""Keep the BLAS libraries single-threaded while the envs run (through ``threadpoolctl``).

The envs make many small BLAS/LAPACK calls: the vector env's step product is a
``(rows, 8) @ (8, N)`` matrix product, the discretisation at reset calls small matrix
exponentials. When OpenBLAS worker threads compete with other processes on a loaded 2-core
machine, each of these calls waits for its threads to be scheduled: measured here,
``(43, 8) @ (8, 4096)`` took 7.2 ms with threads and 0.14 ms with one, and the first single env
ran at 6e3 instead of 9e4 steps/s.

What the envs change in your process: constructing ``WedgeClutchEnv`` or
``WedgeClutchVectorEnv`` (``blas_threads=1``, the default) calls :func:`limit_blas_threads`,
i.e. ``threadpoolctl.threadpool_limits(1, user_api="blas")``, after importing ``scipy.linalg``
so that scipy's library is loaded. That sets every BLAS library loaded in the process at that
moment to one thread; with the pinned wheels these are numpy's and scipy's bundled OpenBLAS.
The setting is process-wide (it also applies to your own numpy and scipy calls) and stays after
the env is closed. OpenMP pools (torch's ``libgomp``: use ``torch.set_num_threads``) are not
touched; CasADi is not touched. To leave everything alone pass ``blas_threads=None`` to the env
(``gym.make(..., blas_threads=None)``); another positive int sets that many threads. Undo it
with ``threadpoolctl.threadpool_limits(None)`` or the object this function returns
(``.restore_original_limits()``).
"""

from __future__ import annotations

from typing import Any


def limit_blas_threads(n: int = 1) -> Any:
    """Set every loaded BLAS library (numpy's and scipy's OpenBLAS) to ``n`` threads.

    Returns the ``threadpoolctl.threadpool_limits`` object (its ``restore_original_limits()``
    undoes the change); ``ValueError`` for anything but a positive int.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"blas_threads must be a positive int or None, got {n!r}")
    import scipy.linalg  # noqa: F401  (loads scipy's BLAS so that it is limited too)
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=n, user_api="blas")

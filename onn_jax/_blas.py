"""Keep the OpenBLAS that XLA's CPU LAPACK kernels call single-threaded.

jaxlib runs its CPU linear algebra (Cholesky, SVD, least squares) through SciPy's
LAPACK, which is OpenBLAS. When XLA's own CPU threads call a threaded OpenBLAS at once,
as they do for a vmapped solve over a large swarm, the process can deadlock with every
thread waiting on a futex. That was seen here with scipy's OpenBLAS and a 256-particle
NG-PSO run; with OPENBLAS_NUM_THREADS=1 the same run finished in 25 s. XLA parallelises
over particles anyway, so one BLAS thread costs little. Importing this module applies
the limit; set ONN_JAX_KEEP_BLAS_THREADS=1 beforehand to leave BLAS alone.
"""

from __future__ import annotations

import os


def limit_blas_threads() -> None:
    """Limit every loaded BLAS to one thread (and later ones, via the environment)."""
    if os.environ.get("ONN_JAX_KEEP_BLAS_THREADS"):
        return
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import scipy.linalg  # noqa: F401  (loads the OpenBLAS behind jaxlib's LAPACK)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")


limit_blas_threads()

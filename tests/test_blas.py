"""Large vmapped solves must not deadlock in OpenBLAS (see onn_jax/_blas.py)."""

import os
import subprocess
import sys

from threadpoolctl import threadpool_info

import onn_jax  # noqa: F401

HERE = os.path.dirname(__file__)


def test_blas_is_single_threaded_after_import():
    blas = [i for i in threadpool_info() if i["user_api"] == "blas"]
    assert blas and all(i["num_threads"] == 1 for i in blas)


def test_large_swarm_natural_gradient_finishes():
    # Without the limit this run hung on every try here (all threads on a futex).
    env = {k: v for k, v in os.environ.items() if k != "ONN_JAX_KEEP_BLAS_THREADS"}
    result = subprocess.run(
        [sys.executable, os.path.join(HERE, "scripts", "large_swarm_solve.py")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "large swarm solve finished" in result.stdout

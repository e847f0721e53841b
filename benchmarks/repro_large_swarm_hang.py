"""Regression script for a fixed hang: a large vmapped batch of small Fisher solves.

Three structured natural-gradient steps of a 1024-particle biped swarm (6144 solves of
11 x 11 blocks). With jaxlib's LAPACK kernels (jax 0.10.2, 2-core CPU) it hung about
half the time: two batched factorisations scheduled at once each waited in
``ParallelBatchMap`` for XLA's intra-op thread pool, which both of them held (a gdb
dump showed ``lapack_spotrf_ffi`` and ``lapack_ssyevd_ffi`` blocked side by side).
:func:`onn_jax.natural_gradient.psd_solve` is now written in jax.numpy; after the
change the script finished 20 times out of 20 in 9 to 18 s under ``timeout 60``. The
test suite checks that the compiled solve has no LAPACK call in it.
"""

import jax
import numpy as np

import onn_jax as oj

spec = oj.NetworkSpec.biped()
t = oj.network.time_grid(spec, 200)
y = oj.closed_form(spec, oj.init_params(jax.random.key(1), spec), t)
swarm = oj.ravel_params(oj.init_params(jax.random.key(0), spec, (1024,)))
for _ in range(3):
    step = oj.natural_gradient.network_natural_gradient(spec, swarm, y, 0.1, 1e-3, t=t)
    swarm = swarm + 0.01 * step
assert np.all(np.isfinite(np.asarray(swarm)))
print("large swarm solve finished")

"""Reproduces an open bug: this CPU run hangs about half the time, threads on a futex.

Three structured natural-gradient steps of a 1024-particle biped swarm (a vmapped batch
of 6144 small Cholesky solves). On the 2-core CI machine, with jax 0.10.2, it finished
in about 8 s or hung until killed, in about equal shares; limiting OpenBLAS to one
thread did not cure it. Run it under `timeout 60` to see which happens. It is not part
of the test suite. The training tests use swarms of 8 to 64 particles, and their runs
have not hung.
"""

import jax
import numpy as np

import onn_jax as oj

spec = oj.NetworkSpec.biped()
t = oj.time_grid(spec, 200)
y = oj.closed_form(spec, oj.init_params(jax.random.key(1), spec), t)
swarm = oj.ravel_params(oj.init_params(jax.random.key(0), spec, (1024,)))
for _ in range(3):
    step = oj.network_natural_gradient(spec, swarm, y, 0.1, 1e-3, t=t)
    swarm = swarm + 0.01 * step
assert np.all(np.isfinite(np.asarray(swarm)))
print("large swarm solve finished")

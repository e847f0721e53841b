"""A vmapped natural gradient over a large swarm: XLA calls LAPACK from many threads."""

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

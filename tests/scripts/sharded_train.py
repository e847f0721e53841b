"""Run by tests/test_sharding.py in a fresh process with 4 XLA host devices."""

import os
import sys

os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax
import numpy as np

import onn_jax as oj
from onn_jax._src.training.loop import initial_loop, loop_step
from onn_jax._src.training.problem import prepare
from onn_jax._src.training.sharding import shard_swarms
from onn_jax._src.training.step import init_swarms
from onn_jax.gaits import nao_walk, steady_cycles
from onn_jax.training import TrainConfig, train

assert len(jax.devices()) == 4, jax.devices()
gait = nao_walk()
t, y = steady_cycles(gait, 2)
spec = oj.NetworkSpec.biped()
config = TrainConfig(num_particles=8, stages=(("bias", 4), ("neurons", 16)), chunk=10)
one = train(jax.random.key(0), spec, t, y, config, period=gait.period)
four = train(jax.random.key(0), spec, t, y, config, period=gait.period, shard=True)
for a, b in zip(one.params, four.params, strict=True):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)
np.testing.assert_allclose(one.history, four.history, rtol=1e-6)
# The swarms really are split: placed over 4 devices and still so after a chunk.

problem = jax.device_put(prepare(spec, config, t, y, gait.period))
settings = config.settings(shard=True)
states = init_swarms(jax.random.key(1), spec, settings, problem)
states = shard_swarms(states)
hp = oj.PSOHyperparams(c3=10.0)
loop = initial_loop(jax.random.key(2), states, 40)
after = jax.jit(loop_step, static_argnums=(0, 1))(
    spec, settings, problem, hp, config.rules(), loop
).states
for x in (states.position, after.position, after.pbest_fitness):
    assert len(x.sharding.device_set) == 4, x.sharding
    assert x.addressable_shards[0].data.shape[1] == 2, x.addressable_shards[
        0
    ].data.shape
print("sharded == unsharded", one.rmse, four.rmse, file=sys.stderr)

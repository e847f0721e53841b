"""The memory guard: XLA's plan of a compiled program against the device's free
memory, checked before the program runs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import onn_jax as oj
from onn_jax._src import memory


def test_a_program_larger_than_the_free_memory_is_refused(monkeypatch):
    @jax.jit
    def double(x):
        return jnp.sin(x) * 2

    x = np.ones((1000, 250), np.float32)  # 1 MB in, 1 MB out
    compiled = memory.compile_checked(double, (), (x,), scale=1000, what="rows")
    plan = memory.planned_bytes(compiled)
    assert 2e6 <= plan <= 4e6  # its argument and its output, and little else
    np.testing.assert_array_equal(compiled(x), double(x))
    assert memory.compiled_count(double) == 1
    monkeypatch.setattr(memory, "free_bytes", lambda device=None: plan // 4)
    y = np.ones((1000, 251), np.float32)  # another shape: compiled and checked anew
    with pytest.raises(memory.MemoryPlanError, match=r"at most about 2\d\d rows"):
        memory.compile_checked(double, (), (y,), scale=1000, what="rows")
    # The kept program is not checked again.
    memory.compile_checked(double, (), (x,), scale=1000, what="rows")


def test_free_memory_is_known_on_this_machine():
    free = memory.free_bytes()
    assert free is None or free > 0


def test_init_params_refuses_a_negative_batch_shape():
    spec = oj.NetworkSpec.biped()
    with pytest.raises(ValueError, match="batch_shape must be a tuple of non-negative"):
        oj.init_params(jax.random.key(0), spec, batch_shape=(-1,))

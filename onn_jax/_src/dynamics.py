"""Simulation of a network of O-neurons: Euler steps of Eq. 1-3 with coupling.

Every neuron carries ``(a, b, e)``, ``e = c - theta(t)`` the deviation of its phase from
the unperturbed one (:mod:`onn_jax.network`'s docstring says why), and one step is

    a <- a + (T1 (1 - a^2) a + Pa) dt                                        (Eq. 1)
    b <- b + (T2 (v1^2 - b^2) b + Pb) dt                                     (Eq. 2)
    e <- e + (b - v1) dt + Pc + Pdc,   Pdc_j = kappa (rho_ij e_i - e_j)     (Eq. 3)

with the output of Eq. 7, ``y_j = clip(sum_k w_jk O(a_jk, c_jk) + bias_j, -M1, M1)``.
:func:`simulate` runs the steps in a ``lax.scan``; :func:`simulated_rmse` sums the
squared error against a reference in the scan's carry instead of storing the outputs.
Started on the unperturbed trajectory with no inputs, ``e`` stays zero and the
outputs equal Eq. 11 (:func:`onn_jax.closed_form`) to rounding.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from onn_jax._src.network import (
    NetworkSpec,
    NetworkState,
    NeuronInputs,
    ONNParams,
    batched,
    check_params,
    check_teaching_signal,
    is_concrete,
    phase_offsets,
    safe_ratio,
    synapse,
)
from onn_jax._src.neuron import NeuronState, amplitude_frequency_step, o_function

Array = jax.Array


def _synapse(spec: NetworkSpec, params: ONNParams, o: Array) -> Array:
    """Eq. 7 of the O-neuron outputs ``o: (..., J, N)``."""
    terms = [params.w[..., k] * o[..., k] for k in range(spec.neurons_per_joint)]
    return synapse(params.bias, terms, spec.M1)


def network_init(spec: NetworkSpec, params: ONNParams) -> NetworkState:
    """Eq. 4 for every neuron: ``a = 1``, ``b = v1``, unperturbed phase (``e = 0``)."""
    v1 = params.v1
    return NetworkState(
        a=jnp.ones_like(v1), b=v1, e=jnp.zeros_like(v1), step=jnp.zeros((), jnp.int32)
    )


def network_phase(spec: NetworkSpec, params: ONNParams, state: NetworkState) -> Array:
    """The phase ``c = theta(t) + e`` of each neuron, ``(J, N)``, at ``t = step dt``."""
    t = state.step.astype(params.v1.dtype) * spec.dt
    return params.v1 * t + phase_offsets(spec, params) + state.e


def network_output(spec: NetworkSpec, params: ONNParams, state: NetworkState) -> Array:
    """Eq. 7 on the current state: the ``J`` outputs, shape ``(J,)``."""
    return _synapse(
        spec, params, o_function(state.a, network_phase(spec, params, state))
    )


def network_step(
    spec: NetworkSpec,
    params: ONNParams,
    state: NetworkState,
    inputs: NeuronInputs | None = None,
) -> NetworkState:
    """Advance every neuron by one Euler step of Eq. 1-3, with coupling ``Pdc``.

    ``inputs`` holds this step's ``Pa, Pb, Pc`` (each ``(J, N)``, scalar or ``None``).
    Unbatched and pure: use it inside your own ``lax.scan`` (e.g. with a simulator that
    computes the inputs from sensors) and ``jax.vmap`` it over a swarm. The output seen
    by the caller is :func:`network_output` of the state before or after the step.
    """
    inputs = NeuronInputs() if inputs is None else inputs
    pa, pb, pc = (0.0 if x is None else x for x in inputs)
    jn, n = spec.num_joints, spec.neurons_per_joint
    leader, follows = spec.coupling_tables()
    v1 = params.v1.reshape(-1)
    e = state.e.reshape(-1)
    rho = safe_ratio(v1, v1[leader])
    pdc = jnp.where(follows, spec.kappa * (rho * e[leader] - e), 0.0).reshape(jn, n)
    b = state.b
    a_next, b_next = amplitude_frequency_step(
        state.a, b, params.v1, dt=spec.dt, T1=spec.T1, T2=spec.T2, pa=pa, pb=pb
    )
    # Eq. 3 for c = theta(t) + e, with theta(t + dt) = theta(t) + v1 dt.
    e_next = state.e + (b - params.v1) * spec.dt + pc + pdc
    return NetworkState(a_next, b_next, e_next, state.step + 1)


def _simulate_single(spec, num_steps, return_states, params, inputs):
    def body(state, step_inputs):
        y = network_output(spec, params, state)
        out = y
        if return_states:
            c = network_phase(spec, params, state)
            out = (y, NeuronState(state.a, state.b, c))
        return network_step(spec, params, state, step_inputs), out

    _, out = jax.lax.scan(body, network_init(spec, params), inputs, length=num_steps)
    return out


def simulated_rmse(spec, num_steps, params, inputs, y_teach, unroll=1):
    """Per-joint RMSE ``(J,)`` of one simulated network against ``y_teach (T, J)``,
    the squared error summed in the scan's carry (no trajectory is stored)."""

    def body(carry, xs):
        state, sse = carry
        step_inputs, y_k = xs
        err = network_output(spec, params, state) - y_k
        return (network_step(spec, params, state, step_inputs), sse + err * err), None

    sse0 = jnp.zeros(spec.num_joints, params.w.dtype)
    carry = (network_init(spec, params), sse0)
    (_, sse), _ = jax.lax.scan(
        body, carry, (inputs, y_teach), length=num_steps, unroll=unroll
    )
    return jnp.sqrt(sse / num_steps)


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _simulate_fitness_jit(spec, num_steps, input_axes, unroll, params, inputs, y_teach):
    fn = functools.partial(simulated_rmse, spec, num_steps, unroll=unroll)
    batch_dims = params.w.ndim - 2
    return batched(fn, batch_dims, (0, input_axes, None))(params, inputs, y_teach)


def _simulate_impl(spec, num_steps, return_states, input_axes, params, inputs):
    fn = functools.partial(_simulate_single, spec, num_steps, return_states)
    batch_dims = params.w.ndim - 2
    return batched(fn, batch_dims, (0, input_axes))(params, inputs)


_simulate_jit = jax.jit(_simulate_impl, static_argnums=(0, 1, 2, 3))


def check_inputs(spec, inputs, num_steps, batch):
    if inputs is None:
        return NeuronInputs(), NeuronInputs()
    if not isinstance(inputs, NeuronInputs):
        raise TypeError(f"inputs must be a NeuronInputs, got {type(inputs).__name__}")
    per_step = (num_steps, spec.num_joints, spec.neurons_per_joint)
    values, axes = {}, {}
    for name in NeuronInputs._fields:
        value = getattr(inputs, name)
        if value is None:
            values[name], axes[name] = None, None
            continue
        value = jnp.asarray(value)
        if value.shape == per_step:
            axes[name] = None
        elif value.shape == batch + per_step:
            axes[name] = 0
        else:
            raise ValueError(
                f"inputs.{name} must have shape {per_step} or {batch + per_step}, got "
                f"{value.shape}"
            )
        if is_concrete(value) and not np.all(np.isfinite(np.asarray(value))):
            raise ValueError(f"inputs.{name} contains NaN or inf")
        values[name] = value
    return NeuronInputs(**values), NeuronInputs(**axes)


def simulate(
    spec: NetworkSpec,
    params: ONNParams,
    num_steps: int,
    inputs: NeuronInputs | None = None,
    *,
    return_states: bool = False,
):
    """Run ``num_steps`` Euler steps of Eq. 1-3 with coupling (``lax.scan``).

    Step ``k`` outputs Eq. 7 of the state at ``t_k = k dt`` and then applies the inputs
    of step ``k``, so an input first shows in the output of step ``k + 1``. Started on
    the unperturbed trajectory, an input-free run equals :func:`closed_form` at ``t_k``.

    Args:
      spec: the network (static).
      params: ``ONNParams`` with any batch shape (vmapped).
      num_steps: ``T``, a positive int (static).
      inputs: optional ``NeuronInputs`` of ``Pa, Pb, Pc`` time series, each
        ``(T, J, N)`` (shared by the batch) or ``batch + (T, J, N)``.
      return_states: also return the neurons' ``NeuronState(a, b, c)``, each
        ``batch + (T, J, N)``.

    Returns:
      Outputs ``batch + (T, J)``; with ``return_states`` a pair ``(outputs, states)``.
    """
    if isinstance(num_steps, bool) or int(num_steps) != num_steps or num_steps < 1:
        raise ValueError(f"num_steps must be a positive integer, got {num_steps!r}")
    batch = check_params(spec, params)
    inputs, axes = check_inputs(spec, inputs, int(num_steps), batch)
    params = ONNParams(*(jnp.asarray(x) for x in params))
    return _simulate_jit(
        spec, int(num_steps), bool(return_states), axes, params, inputs
    )


def time_grid(spec: NetworkSpec, num_steps: int, dtype=jnp.float32) -> Array:
    """The times ``t_k = k dt`` of :func:`simulate`'s steps, ``(num_steps,)``."""
    return jnp.arange(num_steps, dtype=dtype) * jnp.asarray(spec.dt, dtype)


def simulate_fitness(
    spec: NetworkSpec,
    params: ONNParams,
    y_teach: Array,
    inputs: NeuronInputs | None = None,
    *,
    unroll: int = 1,
) -> Array:
    """Per-joint RMSE of :func:`onn_jax.simulate` against ``y_teach (T, J)``,
    ``batch + (J,)``, without storing the trajectory.

    The squared errors ``(y_k - y_teach,k)^2`` of every step are summed in the
    ``lax.scan`` carry, so memory is that of the states, ``O(batch J N)``, against
    ``O(batch T J)`` for ``joint_rmse(simulate(...), y_teach)``; the values are the
    same (float32 sums over T steps, relative differences of order 1e-6). ``inputs``
    as :func:`onn_jax.simulate`, over the same ``T`` steps. ``unroll`` steps of the
    scan form one loop iteration (``lax.scan``'s ``unroll``): on a GPU that lets XLA
    fuse several steps into one kernel, on the CPU it was slower (1 is the default).
    """
    batch = check_params(spec, params)
    y_teach = check_teaching_signal(spec, y_teach)
    if isinstance(unroll, bool) or int(unroll) != unroll or unroll < 1:
        raise ValueError(f"unroll must be a positive integer, got {unroll!r}")
    num_steps = y_teach.shape[0]
    inputs, axes = check_inputs(spec, inputs, num_steps, batch)
    params = ONNParams(*(jnp.asarray(x) for x in params))
    y_teach = y_teach.astype(jnp.result_type(params.w))
    return _simulate_fitness_jit(
        spec, num_steps, axes, int(unroll), params, inputs, y_teach
    )

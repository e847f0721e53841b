"""Fits of recorded and recording-like walks against the least-squares optimum.

Signals: the recorded human walks of ``onn_jax.gaits.recorded_walk`` (if gaitkit is
installed) and synthetic ones (``onn_jax.gaits.gait_like``: 8 harmonics, a
heel-strike bump, 0.5% noise, at 100 Hz, some with 2% stride jitter), each resampled to
the network's step. Every method trains the biped's 3-neuron network from 10 seeds
and is scored by its overall RMSE over the bias + 3-harmonic least-squares optimum of
the detected period (the yardstick of ``onn-jax train``), its worst joint's ratio,
and the iterations (and seconds, pro rata) to 1.10 times the optimum:

- ``onn_jax``: the default ``train`` (NG-PSO, 64 particles a joint, stages of 20,
  300 and 20 iterations), particle 0 of each swarm at the harmonic fit;
- ``onn_jax_pso``: the same with plain PSO (``estimator="none"``);
- ``onn_jax_uniform``: NG-PSO with every particle uniform in the box (the paper's
  start, ``init="random"``);
- ``evosax_pso`` and ``pyswarms_gbest``: one swarm of 64 over the whole network, each
  package's own PSO and defaults, 340 generations (as many network evaluations as
  ``onn_jax``'s 340 iterations of 64 particles a joint), in the same box: the same
  period prior (PySwarms clamps to it; evosax's particles are scored where they are
  clipped to). ``*_start`` also places particle 0 at the same harmonic fit.

Times: each method's first call (compile and run) apart from the median of the
later seeds' calls. JSON into ``results/real_gait_<backend>_<device>.json``.

    python benchmarks/bench_real_gait.py [--seeds 10] [--signals healthy synth0 ...]
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

# The shared helpers beside this script, found however it is run or loaded.
sys.path.insert(0, os.path.dirname(__file__))
from _problem import evosax_pso, flat_box
from _timing import write_result

import onn_jax as oj
from onn_jax import TrainConfig, train
from onn_jax.fitness import harmonic_fit
from onn_jax.gaits import (
    RECORDINGS,
    Trajectory,
    estimate_period,
    gait_like,
    recorded_walk,
    resample,
)
from onn_jax.network import joints_to_params
from onn_jax.training import frequency_bands, harmonic_start, joint_bounds

GENERATIONS = 340  # the default stages' iterations: bias 20 + neurons 300 + d 20
PARTICLES = 64
NEAR = 1.10  # the median bound: time to this many times the optimum
# Synthetic signals: (period s, cycles, seed, stride jitter).
SYNTHETIC = {
    "synth0": (1.18, 6.3, 10, 0.0),
    "synth1": (0.937, 5.2, 11, 0.0),
    "synth2": (1.3333, 4.4, 12, 0.0),
    "synth_jitter0": (1.05, 6.3, 13, 0.02),
    "synth_jitter1": (1.18, 5.1, 14, 0.02),
}


def load_signal(name, dt):
    """``(t, y, period)`` on the grid ``dt``, the period detected on the source's
    own samples."""
    if name in SYNTHETIC:
        period, cycles, seed, jitter = SYNTHETIC[name]
        t, y, _ = gait_like(100, period, cycles, seed, noise=0.005, jitter=jitter)
        traj = Trajectory(t, y, period=estimate_period(t, y).seconds)
    else:
        traj = recorded_walk(name)
    walk = resample(traj, dt)
    return walk.t, walk.values, traj.period


def _per_joint(spec, theta, t, y):
    """Per-joint RMSE ``(J,)`` of flat parameters ``theta`` (closed form, Eq. 11)."""
    params = oj.unravel_params(spec, jnp.asarray(theta, jnp.float32))
    out = np.asarray(oj.closed_form(spec, params, jnp.asarray(t, jnp.float32)))
    return np.sqrt(np.mean((out - y) ** 2, axis=0))


def run_onn(spec, t, y, period, seed, config):
    start = time.perf_counter()
    r = train(jax.random.key(seed), spec, t, y, config, period=period)
    seconds = time.perf_counter() - start
    overall = np.sqrt(np.mean(np.asarray(r.history) ** 2, axis=1))
    return seconds, np.asarray(r.rmse_per_joint), overall


@functools.lru_cache(maxsize=4)
def _evosax_program(spec, t, y, box, first):
    return evosax_pso(spec, t, y, box, PARTICLES, GENERATIONS, first, clip=True)


def run_evosax(spec, t, y, box, first, seed):
    start_fn, chunk = _evosax_program(spec, t, y, box, first)
    begin = time.perf_counter()
    k1, k2 = jax.random.split(jax.random.key(seed))
    state, curve = chunk(start_fn(k1), k2)
    best = np.clip(np.asarray(state.best_solution), *box)  # where it was scored
    seconds = time.perf_counter() - begin
    return seconds, _per_joint(spec, best, t, y), np.asarray(curve)


def run_pyswarms(spec, t, y, box, first, seed, cost):
    """PySwarms' GlobalBestPSO (w 0.7298, c1 = c2 = 1.49618), its objective the same
    jitted Eq. 11 RMSE as evosax's; ``init_pos`` carries the start."""
    import pyswarms as ps

    lower, upper = (np.asarray(b) for b in box)
    pos = np.random.default_rng(seed).uniform(lower, upper, (PARTICLES, len(lower)))
    if first is not None:
        pos[0] = np.asarray(first)
    np.random.seed(seed)  # noqa: NPY002 - PySwarms draws from the global generator
    options = {"c1": 1.49618, "c2": 1.49618, "w": 0.7298}
    opt = ps.single.GlobalBestPSO(
        PARTICLES, len(lower), options=options, bounds=(lower, upper), init_pos=pos
    )
    begin = time.perf_counter()
    _, best = opt.optimize(
        lambda x: np.asarray(cost(jnp.asarray(x, jnp.float32))),
        iters=GENERATIONS,
        verbose=False,
    )
    seconds = time.perf_counter() - begin
    return seconds, _per_joint(spec, best, t, y), np.asarray(opt.cost_history)


def _row(name, method, opt, runs):
    """The JSON row of one method on one signal from its seeds' ``(seconds,
    per_joint (J,), overall best RMSE by iteration)``."""
    optimum = float(np.sqrt(np.mean(opt**2)))
    per_joint = np.stack([r[1] for r in runs])
    ratio = np.sqrt(np.mean(per_joint**2, axis=1)) / optimum
    reached, seconds_to = [], []
    for seconds, _, curve in runs:
        hit = np.nonzero(curve <= NEAR * optimum)[0]
        reached.append(int(hit[0]) + 1 if len(hit) else None)
        seconds_to.append(seconds * reached[-1] / len(curve) if len(hit) else None)
    later = [r[0] for r in runs[1:]]
    got = [s for s in seconds_to[1:] if s is not None]
    return {
        "signal": name,
        "method": method,
        "optimum_rmse": optimum,
        "ratio_per_seed": ratio.tolist(),
        "ratio_median": float(np.median(ratio)),
        "ratio_worst": float(ratio.max()),
        "worst_joint_ratio": float((per_joint / opt).max()),
        "iterations_to_near": reached,
        "seconds_to_near_median": float(np.median(got)) if got else None,
        "first_call_s": runs[0][0],
        "later_call_median_s": float(np.median(later)) if later else None,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument(
        "--signals", nargs="+", default=[*RECORDINGS, *SYNTHETIC], metavar="NAME"
    )
    parser.add_argument("--skip", nargs="*", default=[], help="methods to leave out")
    parser.add_argument("--out", default=None, help="results folder")
    args = parser.parse_args(argv)
    spec = oj.NetworkSpec.biped()
    rows = []

    def save():
        return write_result(
            "real_gait",
            {
                "particles": PARTICLES,
                "generations": GENERATIONS,
                "seeds": args.seeds,
                "near": NEAR,
                "results": rows,
            },
            args.out,
        )

    for name in args.signals:
        t, y, period = load_signal(name, spec.dt)
        _, opt = harmonic_fit(t, y, period, 3)
        bounds = joint_bounds(
            spec, y, frequency_bands(spec, TrainConfig(), t, y, period)
        )
        box = tuple(tuple(map(float, b)) for b in flat_box(spec, bounds))
        start = harmonic_start(spec, t, y, period, bounds)
        first = tuple(map(float, oj.ravel_params(joints_to_params(spec, start))))
        t32, y32 = jnp.asarray(t, jnp.float32), jnp.asarray(y, jnp.float32)

        @jax.jit
        def cost(pop, t32=t32, y32=y32):
            out = jax.vmap(
                lambda th: oj.closed_form(spec, oj.unravel_params(spec, th), t32)
            )(pop)
            return jnp.sqrt(jnp.mean((out - y32) ** 2, axis=(1, 2)))

        key = (tuple(map(float, t)), tuple(map(tuple, np.asarray(y, float))))
        methods = {
            "onn_jax": functools.partial(
                run_onn, spec, t, y, period, config=TrainConfig()
            ),
            "onn_jax_pso": functools.partial(
                run_onn, spec, t, y, period, config=TrainConfig(estimator="none")
            ),
            "onn_jax_uniform": functools.partial(
                run_onn, spec, t, y, period, config=TrainConfig(init="random")
            ),
            "evosax_pso": functools.partial(run_evosax, spec, *key, box, None),
            "evosax_pso_start": functools.partial(run_evosax, spec, *key, box, first),
            "pyswarms_gbest": functools.partial(
                run_pyswarms, spec, t, y, box, None, cost=cost
            ),
            "pyswarms_gbest_start": functools.partial(
                run_pyswarms, spec, t, y, box, first, cost=cost
            ),
        }
        for method, fn in methods.items():
            if method in args.skip:
                continue
            rows.append(
                _row(name, method, opt, [fn(seed) for seed in range(args.seeds)])
            )
            r = rows[-1]
            print(
                f"{name:14s} {method:21s} median {r['ratio_median']:.3f} worst "
                f"{r['ratio_worst']:.3f} worst joint {r['worst_joint_ratio']:.3f}; "
                f"{r['later_call_median_s']:.2f} s a seed",
                flush=True,
            )
        save()  # after every signal: a run cut short keeps what it measured
    print("wrote", save())


if __name__ == "__main__":
    main()

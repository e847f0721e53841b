"""Time to target on the built-in gait: onn_jax NG-PSO against PSO peers, in one run.

Every method minimises the same fitness, the overall RMSE (rad) of the biped network's
Eq. 11 outputs against two steady cycles of :func:`onn_jax.gaits.nao_walk`, inside the
same box (onn_jax's per-joint bounds with harmonic frequency bands, flattened to the 63
parameters of ``ravel_params``). The target is RMSE < 0.05 rad. Per iteration, every
method evaluates ``P`` whole networks: onn_jax's six per-joint swarms of ``P`` particles
together form ``P`` networks, and the peers' one swarm has ``P`` particles of 63
dimensions.

- ``onn_jax_ngpso``, ``onn_jax_ngpso_sampled`` and ``onn_jax_pso``:
  :func:`onn_jax.train` (exact natural gradient over all steps, the same from 32
  stratified steps, ``TrainConfig.fisher_samples``, or c3 = 0), its stages one
  compiled program that stops on the device at the target (no callback), compile
  time measured apart (a first, discarded run). On a GPU also
  ``onn_jax_ngpso_fused`` and ``onn_jax_ngpso_sampled_fused``, the same two with the
  natural gradient from the fused Pallas kernel (``TrainConfig.ng_kernel``).
- ``evosax_pso``: evosax's PSO (its defaults w = 0.75, c1 = 1.5, c2 = 2), jitted
  ask/eval/tell in a ``lax.scan`` of 5 generations, the target tested on the host
  after each, as its users would write it; ``evosax_pso_device``: the same
  generations in one compiled ``lax.while_loop`` that stops at the target.
- ``pyswarms_gbest``: PySwarms' GlobalBestPSO (w = 0.7298, c1 = c2 = 1.49618, bounds)
  with a vectorised NumPy fitness; time to target is its total time scaled by the
  iteration that reached the target (its per-iteration cost is constant).
- ``numpy_algorithm1``: a plain NumPy transcription of Algorithm 1 as the paper's
  authors might have written it: a Python loop over particles, each computing its
  natural gradient from the analytic Eq. 15 Jacobian and a least-squares solve.

Results go to ``benchmarks/results/time_to_target_<backend>_<device>.json``, with each
method's ratio to ``onn_jax_ngpso`` in the same run.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _problem import (
    TARGET,
    evosax_pso,
    evosax_pso_to_target,
    flat_box,
    run_to_target_config,
)
from _timing import write_result

import onn_jax as oj
from onn_jax import TrainConfig, train
from onn_jax.gaits import nao_walk, steady_cycles
from onn_jax.training import frequency_bands, joint_bounds

SAMPLES = 32  # time steps of the sampled-time Gauss-Newton natural gradient


def numpy_outputs(spec, theta, t):
    """Eq. 11 in NumPy for particles ``theta (P, 63)``: ``(P, T, J)``."""
    n, jn, b = spec.neurons_per_joint, spec.num_joints, 3 * spec.neurons_per_joint + 1
    blocks = theta[:, : jn * b].reshape(-1, jn, b)
    w, v1, v2 = (blocks[..., : 3 * n].reshape(-1, jn, n, 3)[..., k] for k in range(3))
    bias = blocks[..., b - 1]
    shift = np.zeros((theta.shape[0], jn))
    for e, (_, j) in enumerate(spec.inter_edges):
        shift[:, j] = theta[:, jn * b + e]
    phase0 = v2 + v1 / v1[..., :1] * shift[..., None]
    c = v1[:, None] * t[None, :, None, None] + phase0[:, None]
    x = np.mod(c, 2 * np.pi)
    first = x < np.pi
    psi = np.where(first, x - np.pi / 2, x - 3 * np.pi / 2)
    phi = psi * psi
    o = np.where(first, 1.0, -1.0) * (1 - phi * (0.5 - phi * 0.0416))
    y = np.sum(w[:, None] * o, axis=-1) + bias[:, None]
    return np.clip(y, -spec.M1, spec.M1), (o, psi, np.where(first, 1.0, -1.0), w, c)


def numpy_rmse(spec, theta, t, y):
    out, _ = numpy_outputs(spec, theta, t)
    return np.sqrt(np.mean((out - y) ** 2, axis=(1, 2)))


def seeded(once, seeds):
    """``once(seed) -> (seconds or None, iterations)`` for seed 0 (compiles, discarded)
    and seeds ``1..seeds``: the median time and iterations to target (None unless
    every seed reached it) and the per-seed figures."""
    t0 = time.perf_counter()
    once(0)
    compile_and_first = time.perf_counter() - t0
    runs = [once(seed) for seed in range(1, seeds + 1)]
    seconds = [r[0] for r in runs]
    reached = all(x is not None for x in seconds)
    return dict(
        seconds_to_target=float(np.median(seconds)) if reached else None,
        iterations_to_target=float(np.median([r[1] for r in runs])),
        seconds_per_seed=seconds,
        iterations_per_seed=[r[1] for r in runs],
        compile_and_first_run_s=compile_and_first,
    )


def run_onn(
    spec, t, y, period, size, estimator, max_iters, seeds, fisher_samples=None,
    ng_kernel="xla",
):  # fmt: skip
    # hp None: train's default, c3 0.5 for the exact estimator and 0 for none.
    config = run_to_target_config(size, estimator, max_iters, fisher_samples, ng_kernel)

    def once(seed):
        # No callback: train runs its stages as one compiled program and stops on the
        # device once every joint is at TARGET, which implies the overall RMSE is. So
        # the whole call is the time to target (at most a few iterations past the
        # first one with an overall RMSE below it, which is the one counted).
        start = time.perf_counter()
        result = train(jax.random.key(seed), spec, t, y, config, period=period)
        total = time.perf_counter() - start
        overall = np.sqrt(np.mean(result.history**2, axis=1))
        if not np.any(overall < TARGET):
            return None, result.iterations
        return total, int(np.argmax(overall < TARGET)) + 1

    return seeded(once, seeds)


def run_evosax_device(spec, t, y, box, size, max_iters, seeds):
    run = evosax_pso_to_target(spec, t, y, box, size, max_iters)

    def once(seed):
        start = time.perf_counter()
        iterations, best = run(jax.random.key(seed))
        iterations, best = int(iterations), float(best)  # the host read ends the run
        return (time.perf_counter() - start if best < TARGET else None), iterations

    return seeded(once, seeds)


def run_evosax(spec, t, y, box, size, max_iters, seeds):
    start, chunk = evosax_pso(spec, t, y, box, size, 5)

    def once(seed):
        key = jax.random.key(seed)
        t_start = time.perf_counter()
        state = start(key)
        for i in range(0, max_iters, 5):
            key, k = jax.random.split(key)
            state, best = chunk(state, k)
            best = np.asarray(best)
            if np.any(best < TARGET):
                it = i + int(np.argmax(best < TARGET)) + 1
                return time.perf_counter() - t_start, it
        return None, max_iters

    return seeded(once, seeds)


def run_pyswarms(spec, t, y, box, size, max_iters):
    import pyswarms as ps

    options = {"c1": 1.49618, "c2": 1.49618, "w": 0.7298}
    np.random.seed(1)  # noqa: NPY002 - PySwarms draws from the global generator
    opt = ps.single.GlobalBestPSO(size, len(box[0]), options=options, bounds=box)
    start = time.perf_counter()
    opt.optimize(lambda x: numpy_rmse(spec, x, t, y), iters=max_iters, verbose=False)
    total = time.perf_counter() - start
    hist = np.asarray(opt.cost_history)
    if not np.any(hist < TARGET):
        return dict(seconds_to_target=None, iterations_to_target=None, run_s=total)
    it = int(np.argmax(hist < TARGET)) + 1
    return dict(
        seconds_to_target=total * it / len(hist), iterations_to_target=it, run_s=total
    )


def run_numpy_algorithm1(spec, t, y, box, size, max_iters, time_limit):
    """Algorithm 1: Eq. 8 (constriction) and an exact natural gradient a particle."""
    rng = np.random.default_rng(1)
    lower, upper = box
    d = len(lower)
    n, jn, b = spec.neurons_per_joint, spec.num_joints, 3 * spec.neurons_per_joint + 1
    sigma = 0.1
    pos = rng.uniform(lower, upper, (size, d))
    vel = np.zeros((size, d))
    pbest, pfit = pos.copy(), numpy_rmse(spec, pos, t, y)
    g = int(np.argmin(pfit))
    start = time.perf_counter()
    for it in range(1, max_iters + 1):
        for i in range(size):  # "for each particle pi" of Algorithm 1
            out, (o, psi, s, w, _) = numpy_outputs(spec, pos[i : i + 1], t)
            jac = np.zeros((len(t), jn, d))
            for j in range(jn):  # Eq. 15: dg/dw, dg/dv1, dg/dv2, and the bias
                do = s[0, :, j] * psi[0, :, j] * (4 * 0.0416 * psi[0, :, j] ** 2 - 1)
                for k in range(n):
                    jac[:, j, j * b + 3 * k] = o[0, :, j, k]
                    jac[:, j, j * b + 3 * k + 1] = t * w[0, j, k] * do[:, k]
                    jac[:, j, j * b + 3 * k + 2] = w[0, j, k] * do[:, k]
                jac[:, j, j * b + b - 1] = 1.0
            jm = jac.reshape(-1, d)
            resid = (y - out[0]).reshape(-1)
            ng = 2 * sigma**2 * np.linalg.lstsq(jm, resid, rcond=None)[0]
            r1, r2 = rng.random(d), rng.random(d)
            vel[i] = (
                0.7298 * vel[i]
                + 1.49618 * r1 * (pbest[i] - pos[i])
                + 1.49618 * r2 * (pbest[g] - pos[i])
                + 0.5 / (2 * sigma**2) * ng
            )
            vel[i] = np.clip(vel[i], -0.2 * (upper - lower), 0.2 * (upper - lower))
            pos[i] = np.clip(pos[i] + vel[i], lower, upper)
            err = numpy_rmse(spec, pos[i : i + 1], t, y)[0]
            if err < pfit[i]:
                pbest[i], pfit[i] = pos[i].copy(), err
                if err < pfit[g]:
                    g = i
        if pfit[g] < TARGET:
            return dict(
                seconds_to_target=time.perf_counter() - start, iterations_to_target=it
            )
        if time.perf_counter() - start > time_limit:
            return dict(
                seconds_to_target=None,
                iterations_to_target=None,
                stopped_after_iterations=it,
                stopped_after_s=time_limit,
            )
    return dict(seconds_to_target=None, iterations_to_target=None)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 256])
    parser.add_argument("--max-iters", type=int, default=300)
    parser.add_argument(
        "--time-limit",
        type=float,
        default=300.0,
        help="seconds before the NumPy Algorithm 1 gives up",
    )
    parser.add_argument(
        "--seeds",
        type=int,
        default=5,
        help="runs a size of the JAX methods, after a compiling one (the NumPy peers "
        "run once)",
    )
    parser.add_argument("--skip", nargs="*", default=[], help="methods to leave out")
    parser.add_argument(
        "--max-size",
        nargs="*",
        default=[],
        help="METHOD=N pairs: largest swarm to run that method on (the NumPy "
        "peers run on one CPU core and take minutes an iteration at 65536)",
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    max_size = {k: int(v) for k, v in (item.split("=") for item in args.max_size)}

    gait = nao_walk()
    t, y = (np.asarray(a, np.float64) for a in steady_cycles(gait, 2))
    spec = oj.NetworkSpec.biped()
    bands = frequency_bands(spec, TrainConfig(), t, y, gait.period)
    box = flat_box(spec, joint_bounds(spec, y, bands))
    rows = []

    def save(complete):
        # Written after every size: a run cut short by a time box keeps its sizes.
        return write_result(
            "time_to_target",
            {
                "target_rmse_rad": TARGET,
                "fitness": "overall RMSE of the biped's Eq. 11 "
                "outputs against 2 steady cycles of nao_walk()",
                "max_iterations": args.max_iters,
                "max_size": max_size,
                "seeds": args.seeds,
                "note": "JAX methods: medians over seeds 1..seeds after a compiling "
                "run (seconds_to_target null unless every seed reached the target); "
                "NumPy peers: one run",
                "complete": complete,
                "results": rows,
            },
            args.out,
        )

    # onn_jax's methods: (estimator, fisher_samples, ng_kernel). The fused kernel runs
    # only on a GPU; elsewhere it would be the XLA path again.
    onn_methods = {
        "onn_jax_ngpso": ("exact", None, "xla"),
        "onn_jax_ngpso_sampled": ("exact", SAMPLES, "xla"),
    }
    if jax.default_backend() == "gpu":
        onn_methods["onn_jax_ngpso_fused"] = ("exact", None, "fused")
        onn_methods["onn_jax_ngpso_sampled_fused"] = ("exact", SAMPLES, "fused")
    onn_methods["onn_jax_pso"] = ("none", None, "xla")
    problem, budget = (spec, t, y, gait.period), (args.max_iters, args.seeds)
    for size in args.sizes:
        methods = {
            name: functools.partial(run_onn, *problem, size, est, *budget, *kernels)
            for name, (est, *kernels) in onn_methods.items()
        }
        methods |= {
            "evosax_pso": lambda size=size: run_evosax(
                spec, t, y, box, size, args.max_iters, args.seeds
            ),
            "evosax_pso_device": lambda size=size: run_evosax_device(
                spec, t, y, box, size, args.max_iters, args.seeds
            ),
            "pyswarms_gbest": lambda size=size: run_pyswarms(
                spec, t, y, box, size, args.max_iters
            ),
            "numpy_algorithm1": lambda size=size: run_numpy_algorithm1(
                spec, t, y, box, size, args.max_iters, args.time_limit
            ),
        }
        found = {}
        for name, fn in methods.items():
            if name in args.skip or size > max_size.get(name, size):
                continue
            res = fn()
            found[name] = res
            print(f"P={size:6d} {name:17s} {res}", flush=True)
        ref = found.get("onn_jax_ngpso", {}).get("seconds_to_target")
        for name, res in found.items():
            secs = res.get("seconds_to_target")
            ratio = secs / ref if (secs is not None and ref) else None
            rows.append(
                {
                    "method": name,
                    "particles": size,
                    **res,
                    "time_ratio_to_onn_jax_ngpso": ratio,
                }
            )
        save(False)
    path = save(True)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""Weak and strong scaling of sharded swarms and MJX rollouts over one host's devices.

Two workloads, each with its particle (or rollout) axis split over the first ``n`` of
the local devices, ``n = 1, 2, 4, ...`` up to all of them:

- ``ngpso``: one chunk of ``--chunk`` NG-PSO generations of :func:`onn_jax.train`'s
  loop (six per-joint swarms, the closed-form fitness over ``--cycles`` gait cycles
  at 100 steps a cycle, the sampled-time natural gradient of ``--fisher-samples``
  steps); the global best is a reduction across the shards;
- ``mjx``: ``--steps`` control steps of closed-loop MJX rollouts of the committed
  walking controller, no communication between shards.

Weak scaling holds ``--per-device`` particles a device (efficiency ``t_1 / t_n``);
strong scaling holds ``--total`` (efficiency ``t_1 / (n t_n)``). Compile time is
recorded apart from the median of ``--repeats`` runs.

Two modes:

- ``--mode sharded`` (default): one process, a 1-D ``Mesh`` named ``"p"`` and
  ``NamedSharding``; jit propagates the placement. ``--host-devices N`` splits the
  CPU into N XLA host devices, to run the same code without GPUs.
- ``--mode distributed``: one process per device through ``jax.distributed`` on
  loopback (each GPU process sees one card; CPU processes use gloo), with the mesh
  over every process's devices. A step's time is the slowest process's.

Results go to ``benchmarks/results/multi_device_<mode>_<backend>_<device>.json``;
``plot_multi_device.py`` draws them.

    python benchmarks/bench_multi_device.py --per-device 262144 --total 1048576
    python benchmarks/bench_multi_device.py --mode distributed --devices 8
    python benchmarks/bench_multi_device.py --host-devices 4 --per-device 512
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def parse(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("sharded", "distributed"), default="sharded")
    parser.add_argument("--workloads", nargs="+", default=["ngpso", "mjx"])
    parser.add_argument("--per-device", type=int, default=1024, help="weak scaling")
    parser.add_argument("--total", type=int, default=None, help="strong scaling")
    parser.add_argument("--mjx-per-device", type=int, default=None)
    parser.add_argument("--mjx-total", type=int, default=None)
    parser.add_argument("--cycles", type=int, default=10, help="gait cycles (ngpso)")
    parser.add_argument("--chunk", type=int, default=5, help="generations timed")
    parser.add_argument("--fisher-samples", type=int, default=16)
    parser.add_argument("--steps", type=int, default=200, help="control steps (mjx)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--devices", type=int, default=None, help="largest n (default: all)"
    )
    parser.add_argument(
        "--host-devices",
        type=int,
        default=None,
        help="split the CPU into this many XLA host devices (CPU runs)",
    )
    parser.add_argument("--out", default=None)
    parser.add_argument("--worker", nargs=3, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    for name in ("per_device", "total", "mjx_per_device", "mjx_total", "chunk"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be positive, got {value}")
    unknown = set(args.workloads) - {"ngpso", "mjx"}
    if unknown:
        parser.error(f"--workloads: unknown {sorted(unknown)}; use ngpso and mjx")
    return args


def device_counts(largest: int) -> list[int]:
    """1, 2, 4, ... up to ``largest``, with ``largest`` itself last."""
    counts = [1]
    while counts[-1] * 2 <= largest:
        counts.append(counts[-1] * 2)
    if counts[-1] != largest:
        counts.append(largest)
    return counts


def plan(args, n: int) -> list[tuple[str, str, int]]:
    """``(workload, scaling, total size)`` of every measurement at ``n`` devices."""
    out = []
    for workload in args.workloads:
        per = args.per_device if workload == "ngpso" else args.mjx_per_device
        total = args.total if workload == "ngpso" else args.mjx_total
        if workload == "mjx":
            per = per or max(args.per_device // 8, 1)
            total = total or (args.total // 8 if args.total else None)
        out.append((workload, "weak", per * n))
        if total is not None:
            if total % n:
                raise SystemExit(f"the {workload} total {total} must divide by {n}")
            out.append((workload, "strong", total))
    return out


class Workloads:
    """The compiled pieces, built once for the run; ``measure`` times one size."""

    def __init__(self, args):
        from _problem import gait_problem

        from onn_jax import training as tr

        self.args = args
        self.problem = gait_problem(args.cycles)
        # The XLA natural gradient, as train(shard=True) takes it (ng_kernel='auto').
        self.config = tr.TrainConfig(
            estimator="exact", fisher_samples=args.fisher_samples, ng_kernel="xla"
        )
        self._walker = None  # (biped, params, gains), loaded on first use
        self._barriers = 0

    def barrier(self):
        """Wait for every process (a no-op in one process). A compiled program's
        first cross-process collective gives its peers 30 s to join (gloo on the
        CPU), and one process may still be compiling MJX for longer than that."""
        import jax

        if jax.process_count() == 1:
            return
        # The coordination service's barrier: no collective, so no such deadline.
        # (jax.distributed exposes no barrier of its own.)
        from jax._src import distributed

        self._barriers += 1
        distributed.global_state.client.wait_at_barrier(
            f"onn_jax_bench_{self._barriers}", 600_000
        )

    def ngpso(self, mesh, size):
        import jax
        from _timing import time_jitted
        from jax.sharding import NamedSharding
        from jax.sharding import PartitionSpec as P

        from onn_jax.pso import SwarmState

        particle = NamedSharding(mesh, P(None, "p"))
        replicated = NamedSharding(mesh, P())
        placed = SwarmState(
            particle, particle, particle, particle, replicated, replicated, replicated
        )
        problem, config, length = self.problem, self.config, self.args.chunk
        # Drawn and scored straight into their shards: no device holds the whole
        # swarm, as none may at the largest sizes.
        states = jax.jit(
            lambda key: problem.init(config, size, key), out_shardings=placed
        )(jax.random.key(0))

        def chunk(key, states):
            return problem.chunk(config, length, key, states)

        res = time_jitted(
            chunk,
            jax.random.key(1),
            states,
            repeats=self.args.repeats,
            after_compile=self.barrier,
        )
        spec = problem.spec
        res["generation_s"] = res["run_s_median"] / length
        res["neuron_steps"] = (
            size * spec.num_joints * spec.neurons_per_joint * problem.t.shape[0]
        )
        return res

    def mjx(self, mesh, size):
        import jax
        import jax.numpy as jnp
        from _timing import time_jitted
        from jax.sharding import NamedSharding
        from jax.sharding import PartitionSpec as P

        import onn_jax as oj
        from onn_jax.sim import RolloutConfig, make_biped, rollout, walker_params

        spec, steps, config = self.problem.spec, self.args.steps, RolloutConfig()
        if self._walker is None:
            params, gains = walker_params()
            start = oj.closed_form(spec, params, jnp.zeros(1))[0]
            self._walker = make_biped(start, config), params, gains
        biped, params, gains = self._walker
        batch = NamedSharding(mesh, P("p"))

        def broadcast(tree):
            return jax.tree.map(lambda x: jnp.broadcast_to(x, (size, *x.shape)), tree)

        batch_p, batch_g = jax.jit(broadcast, out_shardings=batch)((params, gains))

        def run(p, g):
            return rollout(biped, spec, p, steps, g, config=config).score

        res = time_jitted(
            run, batch_p, batch_g, repeats=self.args.repeats, after_compile=self.barrier
        )
        sub = config.model.substeps
        res["physics_steps_per_s"] = size * steps * sub / res["run_s_median"]
        return res

    def measure(self, mesh, workload, size):
        return getattr(self, workload)(mesh, size)


def run_counts(args, devices, counts, report):
    """Measure every planned size at every device count in ``counts``."""
    import numpy as np
    from jax.sharding import Mesh

    work = Workloads(args)
    for n in counts:
        mesh = Mesh(np.asarray(devices[:n]), ("p",))
        for workload, scaling, size in plan(args, n):
            res = work.measure(mesh, workload, size)
            report(
                dict(workload=workload, scaling=scaling, devices=n, size=size, **res)
            )


def efficiencies(rows):
    """Add ``efficiency`` to each row against the one-device row of its series."""
    for row in rows:
        base = [
            r
            for r in rows
            if r["workload"] == row["workload"]
            and r["scaling"] == row["scaling"]
            and r["devices"] == 1
        ]
        if not base:
            continue
        t1, tn = base[0]["run_s_median"], row["run_s_median"]
        if row["scaling"] == "weak":
            row["efficiency"] = t1 / tn
        else:
            row["efficiency"] = t1 / (row["devices"] * tn)
    return rows


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def gpu_count() -> int:
    """The host's GPUs, counted without starting JAX (a parent that held the cards
    would leave its workers no memory)."""
    try:
        listing = subprocess.run(
            ["nvidia-smi", "-L"], capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return 0
    return sum(line.startswith("GPU ") for line in listing.splitlines())


def distributed(args, argv):
    """Launch ``n`` worker processes for every device count; collect their rows."""
    gpus = gpu_count()
    largest = args.devices or gpus or 2
    if gpus and largest > gpus:
        raise SystemExit(f"--devices {largest}: this host has {gpus} GPUs")
    rows = []
    for n in device_counts(largest):
        port = free_port()
        procs, logs = [], []
        for rank in range(n):
            env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
            if gpus:
                env["CUDA_VISIBLE_DEVICES"] = str(rank)
            else:
                env["JAX_PLATFORMS"] = "cpu"
            cmd = [sys.executable, __file__, *argv, "--worker", str(port), str(rank)]
            cmd += [str(n)]
            # A file, not a pipe: a worker blocked on a full pipe would stall the
            # collectives of all the others.
            logs.append(tempfile.TemporaryFile("w+"))
            procs.append(
                subprocess.Popen(
                    cmd, stdout=logs[-1], stderr=subprocess.STDOUT, text=True, env=env
                )
            )
        outputs = []
        for p, log in zip(procs, logs, strict=True):
            p.wait()
            log.seek(0)
            outputs.append(log.read())
            log.close()
        failed = [
            f"worker {rank} of {n} failed ({p.returncode}):\n{out[-3000:]}"
            for rank, (p, out) in enumerate(zip(procs, outputs, strict=True))
            if p.returncode
        ]
        if failed:
            raise SystemExit("\n".join(failed))
        per_rank = [
            [json.loads(ln[5:]) for ln in out.splitlines() if ln.startswith("ROW: ")]
            for out in outputs
        ]
        for group in zip(*per_rank, strict=True):
            # A step ends when its slowest process ends.
            slowest = max(group, key=lambda r: r["run_s_median"])
            row = dict(slowest, processes=n)
            row["compile_s"] = max(r["compile_s"] for r in group)
            rows.append(row)
            print(row, flush=True)
    return rows


def worker(args):
    port, rank, n = args.worker
    import jax

    if os.environ.get("JAX_PLATFORMS") == "cpu":  # CPU collectives need gloo
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(f"127.0.0.1:{port}", num_processes=n, process_id=rank)
    devices = jax.devices()
    assert len(devices) == n, devices

    def report(row):
        print("ROW: " + json.dumps(row), flush=True)

    run_counts(args, devices, [n], report)
    jax.distributed.shutdown()


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse(argv)
    if args.host_devices and args.mode == "sharded" and not args.worker:
        flag = f"--xla_force_host_platform_device_count={args.host_devices}"
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flag).strip()
        os.environ.setdefault("JAX_PLATFORMS", "cpu")
    sys.path.insert(0, HERE)
    if args.worker:
        worker(args)
        return
    if args.mode == "distributed":
        rows = distributed(args, argv)
    else:
        import jax

        devices = jax.devices()
        largest = args.devices or len(devices)
        if largest > len(devices):
            raise SystemExit(f"--devices {largest}: only {len(devices)} devices here")
        rows = []

        def report(row):
            rows.append(row)
            print(row, flush=True)

        run_counts(args, devices, device_counts(largest), report)
    from _timing import write_result

    path = write_result(
        f"multi_device_{args.mode}",
        {
            "mode": args.mode,
            "ngpso": f"6 joints x 3 neurons, {args.cycles * 100} steps, closed-form "
            f"fitness, exact natural gradient at {args.fisher_samples} sampled steps, "
            f"chunk of {args.chunk} generations",
            "mjx": f"{args.steps} control steps of the walking controller",
            "host_devices": args.host_devices,
            "note": "weak: size = per-device size x devices, efficiency t1 / tn; "
            "strong: fixed size, efficiency t1 / (n tn); run_s_median of one call",
            "results": efficiencies(rows),
        },
        args.out,
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

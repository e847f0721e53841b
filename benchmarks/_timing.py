"""Timing helper shared by the benchmarks: compile time apart from run time, buffer
sizes and launch counts of the compiled program, JSON."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import re
import shlex
import statistics
import sys
import time

import jax

from onn_jax.experiments import library_versions


def environment() -> dict:
    """Device, library versions and host facts to store beside every measurement."""
    devices = jax.devices()
    versions = library_versions()
    cpu_model = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            names = [
                ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")
            ]
        cpu_model = names[0] if names else cpu_model
    except OSError:
        pass
    return {
        "backend": jax.default_backend(),
        "cpu_model": cpu_model,
        "device_kind": devices[0].device_kind,
        "device_count": len(devices),
        "host_cpus": os.cpu_count(),
        # the cores this process may run on (a `taskset` gives fewer than the host's)
        "usable_cpus": len(os.sched_getaffinity(0)),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": versions,
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "python " + " ".join(shlex.quote(a) for a in sys.argv),
    }


def time_jitted(
    fn,
    *args,
    repeats: int = 3,
    after_compile=None,
    count_kernels: bool = False,
    hlo_path: str | None = None,
    outputs: list | None = None,
) -> dict:
    """Compile ``jax.jit(fn)`` for ``args`` (timed apart), then time ``repeats`` runs.

    ``after_compile``, if given, is called between the compile and the first run
    (a barrier, so that processes that compile at different speeds start together).
    Returns compile seconds, every run's seconds, their median and minimum, and
    the compiled buffer sizes (:func:`memory_bytes`); with ``count_kernels``, also
    ``kernels``, :func:`kernel_counts` of the compiled program. ``hlo_path``, if
    given, receives the compiled program's HLO text (to see what each kernel does).
    ``outputs``, if given, receives the warm-up run's result (to check it without a
    second compile).
    """
    jitted = jax.jit(fn)
    start = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    compile_s = time.perf_counter() - start
    facts = memory_bytes(compiled)
    hlo = compiled.as_text() if count_kernels or hlo_path is not None else None
    if count_kernels:
        facts["kernels"] = kernel_counts(hlo)
    if hlo_path is not None:
        os.makedirs(os.path.dirname(hlo_path) or ".", exist_ok=True)
        with open(hlo_path, "w") as f:
            f.write(hlo)
    if after_compile is not None:
        after_compile()
    first = jax.block_until_ready(compiled(*args))  # warm-up: first-touch allocations
    if outputs is not None:
        outputs.append(first)
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - start)
    return {
        "compile_s": compile_s,
        "run_s": runs,
        "run_s_median": statistics.median(runs),
        "run_s_min": min(runs),
        **facts,
    }


# Instructions of compiled HLO that launch no work of their own.
_NOT_KERNELS = frozenset(
    {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "while",
     "conditional", "call", "after-all"}
)  # fmt: skip


def kernel_counts(hlo: str) -> dict:
    """The operations that launch work in a compiled program's HLO text, counted
    statically: fusions, copies, sorts, custom calls and the like, in the entry
    computation and in the loops' bodies and conditions, not inside the fused or
    reducer computations that those call. ``{"total": n, "loop_bodies": [n for
    each while body]}``. On a GPU each is about one kernel launch, so a loop body's
    count is the launches of one iteration: a diagnostic of launch overhead, not a
    profile.
    """
    ops: dict[str, list[str]] = {}
    called, bodies, name = set(), [], None
    for line in hlo.splitlines():
        if line and not line[0].isspace() and line.rstrip().endswith("{"):
            name = re.match(r"(?:ENTRY\s+)?%?([\w.\-]+)", line).group(1)
            ops[name] = []
        elif line.startswith("}"):
            name = None
        elif name is not None and " = " in line:
            rest = line.split(" = ", 1)[1]
            # The opcode is the first `word(` after the result's type.
            op = re.search(r"(?<![\w.%\-])([a-z][a-z0-9\-]*)\(", rest)
            if op:
                ops[name].append(op.group(1))
            called.update(re.findall(r"(?:calls|to_apply)=%?([\w.\-]+)", rest))
            bodies += re.findall(r"body=%?([\w.\-]+)", rest)

    def count(computation):
        return sum(op not in _NOT_KERNELS for op in ops.get(computation, []))

    return {
        "total": sum(count(c) for c in ops if c not in called),
        "loop_bodies": [count(b) for b in bodies],
    }


def memory_bytes(compiled) -> dict:
    """XLA's buffer plan of a compiled function: arguments, outputs and temporaries
    (bytes; the peak device memory of one call is about their sum)."""
    try:
        stats = compiled.memory_analysis()
    except (AttributeError, NotImplementedError, RuntimeError):
        stats = None
    if stats is None:
        return {}
    return {
        "argument_bytes": int(stats.argument_size_in_bytes),
        "output_bytes": int(stats.output_size_in_bytes),
        "temp_bytes": int(stats.temp_size_in_bytes),
    }


def write_result(name: str, payload: dict, directory: str | None = None) -> str:
    """Write ``payload`` and :func:`environment` to ``results/<name>_<device>.json``."""
    env = environment()
    directory = directory or os.path.join(os.path.dirname(__file__), "results")
    os.makedirs(directory, exist_ok=True)
    device = env["device_kind"].lower().replace(" ", "-")
    path = os.path.join(directory, f"{name}_{env['backend']}_{device}.json")
    with open(path, "w") as f:
        json.dump({"benchmark": name, "environment": env, **payload}, f, indent=2)
    return path

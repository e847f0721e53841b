"""Timing helper shared by the benchmarks: compile time apart from run time, JSON."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import os
import platform
import statistics
import time

import jax


def environment() -> dict:
    """Device, library versions and host facts to store beside every measurement."""
    devices = jax.devices()
    versions = {}
    for name in ("jax", "jaxlib", "numpy", "optax", "chex", "mujoco", "mujoco-mjx"):
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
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
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": versions,
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def time_jitted(fn, *args, repeats: int = 3, after_compile=None) -> dict:
    """Compile ``jax.jit(fn)`` for ``args`` (timed apart), then time ``repeats`` runs.

    ``after_compile``, if given, is called between the compile and the first run
    (a barrier, so that processes that compile at different speeds start together).
    Returns compile seconds, every run's seconds, their median and minimum, and
    the compiled buffer sizes (:func:`memory_bytes`).
    """
    jitted = jax.jit(fn)
    start = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    compile_s = time.perf_counter() - start
    memory = memory_bytes(compiled)
    if after_compile is not None:
        after_compile()
    jax.block_until_ready(compiled(*args))  # warm-up: first-touch allocations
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
        **memory,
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

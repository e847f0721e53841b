"""Compiled programs checked against the device's free memory before they run.

XLA plans a program's memory when it compiles it: its arguments, its outputs and its
temporaries. Compiling allocates none of it, so the plan can be read before the
first run. A swarm too large for the machine would otherwise swap or be killed
mid-run (65536 particles of the default training plan about 10 GB on a CPU).
:func:`compile_checked` compiles a jitted function once for each set of static
arguments and argument shapes, compares XLA's plan with what the device has free,
and refuses a program that cannot fit with both figures and a size that would.
What is built on the host before any program (a batch of controllers, a gait, a
history) is estimated from its sizes and checked the same way (:func:`check_host`).
"""

from __future__ import annotations

import collections

import jax

from onn_jax._src.host import MemoryPlanError, gb, host_free_bytes


def free_bytes(device=None) -> int | None:
    """Bytes free for a new program on ``device`` (default: the first device), or
    None where the platform does not say: for a CPU the host's available memory
    (:func:`host_free_bytes`), for an accelerator its allocator's limit less what is
    in use."""
    device = jax.devices()[0] if device is None else device
    if device.platform == "cpu":
        return host_free_bytes()
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if not stats or "bytes_limit" not in stats:
        return None
    return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))


def planned_bytes(compiled) -> int | None:
    """XLA's memory plan of a compiled program on one device: arguments, outputs
    and temporaries, less what outputs share with donated arguments. None if the
    backend gives no plan."""
    analysis = compiled.memory_analysis()
    if analysis is None:
        return None
    return int(
        analysis.argument_size_in_bytes
        + analysis.output_size_in_bytes
        + analysis.temp_size_in_bytes
        - analysis.alias_size_in_bytes
    )


# Compiled programs, least recently used first.
_COMPILED: collections.OrderedDict = collections.OrderedDict()
_KEPT = 32


def _signature(tree) -> tuple:
    leaves, treedef = jax.tree.flatten(tree)
    return treedef, tuple(
        (getattr(x, "shape", ()), str(getattr(x, "dtype", type(x))),
         getattr(x, "sharding", None))
        for x in leaves
    )  # fmt: skip


def compile_checked(fn, static: tuple, dynamic: tuple, *, scale: int, what: str):
    """``fn`` (a ``jax.jit`` whose leading arguments ``static`` are its static ones)
    compiled for the arguments ``dynamic``, after checking XLA's plan against
    :func:`free_bytes`; call the result with ``*dynamic``.

    Compiled once for each ``static`` and each shape, dtype and sharding of
    ``dynamic`` (the last few are kept). ``scale`` is the size that the plan grows
    with (the particles) and ``what`` names it, for the message of the
    :class:`MemoryPlanError` raised when the plan exceeds the free memory.
    """
    tag = (fn, static, _signature(dynamic))
    compiled = _COMPILED.pop(tag, None)
    if compiled is None:
        compiled = fn.lower(*static, *dynamic).compile()
        need = planned_bytes(compiled)
        device = jax.devices()[0]
        free = free_bytes(device)
        if need is not None and free is not None and need > free:
            fits = max(int(scale * free / need), 0)
            raise MemoryPlanError(
                f"this run needs {gb(need)} on {device.platform} (XLA's plan for "
                f"{scale} {what}) and {gb(free)} are free: use at most about "
                f"{fits} {what}"
            )
    _COMPILED[tag] = compiled  # now the most recently used
    while len(_COMPILED) > _KEPT:
        _COMPILED.popitem(last=False)
    return compiled


def compiled_count(fn) -> int:
    """How many compiled programs of ``fn`` are kept (for no-recompile tests)."""
    return sum(1 for tag in _COMPILED if tag[0] is fn)

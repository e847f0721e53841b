"""The host's cores and memory, and what a command is about to build on it checked
against its memory from its sizes before anything is allocated. No JAX here: the
checks run before JAX loads, and in modules that never load it."""

from __future__ import annotations

import os


def cores() -> int:
    """The cores this process may run on (its affinity mask, which ``taskset`` and
    container limits narrow), else the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class MemoryPlanError(ValueError):
    """A program or a batch needs more memory than its device or host has free."""


def host_free_bytes() -> int | None:
    """The host's available memory (``MemAvailable`` of ``/proc/meminfo`` on Linux,
    else free pages), or None where the system does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_host(need: float, what: str, *, each: float | None = None, unit: str = ""):
    """Raise :class:`MemoryPlanError` before anything is allocated when ``need``
    bytes (an estimate from the sizes: a lower bound) exceed the host's available
    memory, naming ``what`` and, given the bytes of ``each`` ``unit``, the most that
    fit."""
    free = host_free_bytes()
    if free is None or need <= free:
        return
    most = f": at most about {int(free // each)} {unit}" if each else ""
    raise MemoryPlanError(
        f"{what} needs at least {gb(need)} of memory and {gb(free)} are free{most}"
    )


def gb(x: float) -> str:
    """Bytes as gigabytes, three figures."""
    return f"{x / 1e9:.3g} GB"

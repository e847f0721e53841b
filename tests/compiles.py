"""Counting XLA compilations, for the no-recompile tests: JAX records an event each
time it compiles a program for a backend (``jax.monitoring``), whatever cache the
library keeps, so the count needs nothing private."""

from __future__ import annotations

import contextlib

import jax

_EVENT = "/jax/core/compile/backend_compile_duration"


@contextlib.contextmanager
def count_compiles():
    """``with count_compiles() as seen: ...``; ``len(seen)`` programs compiled."""
    seen: list[str] = []

    def listener(event, duration, **kwargs):
        if event == _EVENT:
            seen.append(event)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield seen
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)

"""Ctrl-C (and SIGTERM, which a command treats alike) at safe points: a signal to a
handler of one's own inside a block, or held until a block is done. Standard library
only, so the command line can use it before JAX loads."""

from __future__ import annotations

import contextlib
import signal

STOPS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def sigint_handler(handler, signums=(signal.SIGINT,)):
    """Each signal of ``signums`` (default SIGINT) goes to ``handler(signum, frame)``
    inside the block, and to the handler that was there again after it; an ignored
    signal stays ignored. Python sets handlers in the main thread only, and cannot
    restore one set outside Python: there the block runs unchanged."""
    previous = {s: signal.getsignal(s) for s in signums}
    # An ignored signal (a background job's SIGINT, nohup's) stays ignored.
    previous = {s: h for s, h in previous.items() if h is not signal.SIG_IGN}
    try:
        if None in previous.values():  # a handler set outside Python: leave it alone
            raise ValueError
        for s in previous:
            signal.signal(s, handler)
    except ValueError:  # or not the main thread
        yield
        return
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def sigint_after():
    """Hold a Ctrl-C or SIGTERM that arrives inside the block until the block is
    done, then deliver it to the handler that was there. An interrupt raised inside a
    constructor (``zipfile.ZipFile``, ``tqdm``) leaves a half-made object whose
    ``__del__`` prints a traceback later; and a checkpoint saved in the interrupt's
    own handler must not be cut short by a second Ctrl-C."""
    held = []
    try:
        with sigint_handler(lambda signum, _: held.append(signum), STOPS):
            yield
    finally:
        if held:
            signal.raise_signal(held[0])

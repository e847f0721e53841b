"""Ctrl-C at safe points: SIGINT to a handler of one's own inside a block, or held
until a block is done. Standard library only, so the command line can use it before
JAX loads."""

from __future__ import annotations

import contextlib
import signal


@contextlib.contextmanager
def sigint_handler(handler):
    """SIGINT goes to ``handler(signum, frame)`` inside the block, and to the handler
    that was there again after it. Python sets handlers in the main thread only, and
    cannot restore one set outside Python: there the block runs unchanged."""
    previous = signal.getsignal(signal.SIGINT)
    try:
        if previous is None:  # a handler set outside Python: leave it alone
            raise ValueError
        signal.signal(signal.SIGINT, handler)
    except ValueError:  # or not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def sigint_after():
    """Hold a Ctrl-C that arrives inside the block until the block is done, then
    deliver it to the handler that was there. An interrupt raised inside a
    constructor (``zipfile.ZipFile``, ``tqdm``) leaves a half-made object whose
    ``__del__`` prints a traceback later; and a checkpoint saved in the interrupt's
    own handler must not be cut short by a second Ctrl-C."""
    held = []
    try:
        with sigint_handler(lambda *_: held.append(True)):
            yield
    finally:
        if held:
            signal.raise_signal(signal.SIGINT)

"""The ``onn-jax`` command line: parse and check the options, call the library, report.

Every bad input ends in one line on stderr that names the option and what it takes,
and exit status 2; Ctrl-C ends a run with status 130 (``train`` saves its state
first). Long steps say what they are doing: XLA's compile, then a progress bar or a
timer. The options are :mod:`cli.options`, the commands
:mod:`cli.commands`, what they print :mod:`cli.console` and every file
they write :mod:`cli.write`.
"""

from __future__ import annotations

import contextlib
import os
import sys

from onn_jax._src.cli import console
from onn_jax._src.cli.commands import MAX_SEED, load_teaching_signal
from onn_jax._src.cli.console import TrainProgress, compilation_cache, warnings_as_lines
from onn_jax._src.cli.options import build_parser, stage_list
from onn_jax._src.cli.write import output_directory

__all__ = [
    "MAX_SEED",
    "TrainProgress",
    "build_parser",
    "load_teaching_signal",
    "main",
    "output_directory",
    "run",
    "stage_list",
]


def main(argv: list[str] | None = None) -> int:
    """Run one ``onn-jax`` command; returns the exit status (2: bad input, 130:
    interrupted, 1: an unexpected error, said in one line)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help (0), or a bad option, said in one line (2)
        return done.code
    # After parsing, so that --help and a bad option need no JAX; before anything
    # compiles, since JAX reads the cache settings at the first compile.
    compilation_cache()
    if args.command == "compare":
        # Recorded in the outputs as the command that made them.
        args.argv = list(sys.argv[1:] if argv is None else argv)
    warnings_as_lines(args.command)
    try:
        with console.interrupts():
            code = args.func(args)
        # A Ctrl-C that Python dropped on the way; a command that returns 130 or 143
        # caught it and has said so already (train's "state saved").
        if console.INTERRUPTED.is_set() and code not in (130, 143):
            raise KeyboardInterrupt
        return code
    except KeyboardInterrupt:
        if console.TERMINATED.is_set():
            print(f"\nonn-jax {args.command}: terminated (SIGTERM)", file=sys.stderr)
            return 143
        print(f"\nonn-jax {args.command}: interrupted", file=sys.stderr)
        return 130
    except ValueError as err:  # bad settings or data: say why, no traceback
        print(f"onn-jax {args.command}: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a path that cannot be read or written
        what = err.strerror or str(err)
        where = f": {err.filename}" if err.filename else ""
        print(f"onn-jax {args.command}: {what}{where}", file=sys.stderr)
        return 2
    except Exception as err:
        if os.environ.get("ONN_JAX_TRACEBACK"):
            raise
        print(
            f"onn-jax {args.command}: unexpected error ({type(err).__name__}: {err}); "
            "set ONN_JAX_TRACEBACK=1 to see where",
            file=sys.stderr,
        )
        return 1


def _leave(signum, frame):
    """Before and after a command's own handler: Ctrl-C or SIGTERM while Python
    imports (nothing to save yet) ends the process at once, in one line."""
    import signal

    code = 130 if signum == signal.SIGINT else 143
    with contextlib.suppress(OSError):  # stderr may be closed
        os.write(2, b"\nonn-jax: interrupted\n")
    os._exit(code)


def run() -> None:
    """The console script: :func:`main`, then exit. Ctrl-C and SIGTERM end it at any
    moment in one line, 130 and 143 (:func:`_leave` until the command installs its
    own handler, which saves a run's state). After either it leaves at once
    (``os._exit``): XLA may still be compiling on its own threads, and tearing the
    interpreter down under them crashed the process (exit 139). A closed stderr or
    stdout is taken as ``/dev/null``, so that the run still writes its files."""
    import signal

    from onn_jax._src.interrupts import STOPS

    for signum in STOPS:
        if signal.getsignal(signum) is not signal.SIG_IGN:  # nohup's, say: kept
            signal.signal(signum, _leave)
    for name in ("stdout", "stderr"):
        if getattr(sys, name) is None:  # the descriptor was closed at start-up
            setattr(sys, name, open(os.devnull, "w"))
    code = main()
    if code in (130, 143):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)

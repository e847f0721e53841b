"""What the ``onn-jax`` commands say on the console: long steps with their time, a
progress bar for training, warnings as one line, and plain-text tables. Also where
XLA's compiled programs are kept between runs."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
import warnings


@contextlib.contextmanager
def step(text: str, quiet: bool):
    """Say what a long step without its own progress does, then how long it took.
    On a terminal the elapsed time counts up meanwhile."""
    if quiet:
        yield
        return
    start = time.perf_counter()
    if sys.stderr.isatty():
        from rich.console import Console

        with Console(stderr=True).status(f"{text} ...", spinner="line"):
            yield
    else:
        print(f"{text} ...", file=sys.stderr, flush=True)
        yield
    print(f"{text}: done in {time.perf_counter() - start:.1f} s", file=sys.stderr)


def warnings_as_lines(command: str):
    """Show library warnings (a trajectory's unlikely units, say) as one line."""

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"onn-jax {command}: warning: {message}", file=sys.stderr)

    warnings.showwarning = show


def compilation_cache() -> None:
    """Keep XLA's compiled programs on disk between runs (JAX's persistent
    compilation cache), so that a second run of the same settings starts in seconds
    instead of after the compile. ``JAX_COMPILATION_CACHE_DIR`` chooses the folder
    (default ``~/.cache/onn_jax/xla``, capped at 1 GB; a folder given there keeps
    JAX's own size setting); ``ONN_JAX_CACHE=0`` turns it off."""
    import jax

    if os.environ.get("ONN_JAX_CACHE", "1") == "0":
        return
    if jax.config.jax_compilation_cache_dir:
        # A folder of the user's: its size policy is theirs too. JAX's size cap
        # needs a time stamp beside every entry, which writers without the cap do
        # not leave, so capping a shared folder would fail on their entries.
        return
    base = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    jax.config.update("jax_compilation_cache_dir", os.path.join(base, "onn_jax", "xla"))
    if jax.config.jax_compilation_cache_max_size == -1:
        jax.config.update("jax_compilation_cache_max_size", 2**30)


def table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """A plain-text table: ``columns`` are ``(key, heading, format)``."""
    cells = [[format(r[k], f) if r[k] is not None else "-" for k, _, f in columns]
             for r in rows]  # fmt: skip
    widths = [
        max(len(h), *(len(c[i]) for c in cells)) for i, (_, h, _) in enumerate(columns)
    ]
    line = "  ".join(h.rjust(w) for (_, h, _), w in zip(columns, widths, strict=True))
    body = [
        "  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells
    ]
    return "\n".join([line, *body])


def say_network(spec, needed) -> str:
    text = f"network: {spec.neurons_per_joint} O-neurons a joint"
    if needed is not None:
        text += (
            f" (--neurons auto: the joints need {', '.join(map(str, needed))}; "
            f"v1 up to {spec.v1_max:.3g} rad/s, dt {spec.dt:.4g} s)"
        )
    return text


# Set by the command line's SIGINT handler (``interrupts``), which also raises
# KeyboardInterrupt as Python's own does.
INTERRUPTED = threading.Event()
TERMINATED = threading.Event()  # the interrupt was SIGTERM's


@contextlib.contextmanager
def interrupts():
    """Ctrl-C raises KeyboardInterrupt as usual, and so does SIGTERM (a run killed
    politely saves its state as after Ctrl-C); either is remembered: Python drops an
    exception raised inside a garbage-collector callback (JAX runs one), so a signal
    landing there would be lost; :class:`TrainProgress` raises it again at the next
    chunk. Python reports such a dropped exception with its traceback
    (``sys.unraisablehook``); a dropped KeyboardInterrupt is not reported, since it is
    not lost. Outside the main thread (no signal handlers there) nothing changes."""
    import signal

    from onn_jax._src.interrupts import STOPS, sigint_handler

    INTERRUPTED.clear()
    TERMINATED.clear()

    def handler(signum, frame):
        INTERRUPTED.set()
        if signum == signal.SIGTERM:
            TERMINATED.set()
        raise KeyboardInterrupt

    report = sys.unraisablehook

    def unraisable(info):
        if not isinstance(info.exc_value, KeyboardInterrupt):
            report(info)

    sys.unraisablehook = unraisable
    try:
        with sigint_handler(handler, STOPS):
            yield
    finally:
        sys.unraisablehook = report


class TrainProgress:
    """``train``'s callback on the console: a "compiling" line if the first chunk
    has not returned within a second (checks that fail fail sooner, so a bad input
    stays one line), then a bar over the planned iterations, whose total never
    changes: a stage that stops early moves the bar past its unused budget, and the
    postfix counts the iterations actually run. ``label`` names the method."""

    def __init__(self, stages, quiet: bool, label: str = "NG-PSO"):
        import threading

        self.stages = [(n, b) for n, b in stages if b > 0]
        self.quiet = quiet
        self.label = label
        self.bar = None
        self.stage = 0  # index into self.stages
        self.spent = 0  # iterations of the current stage
        self.iterations = 0  # run in all (the bar also counts budgets passed over)
        self.start = time.perf_counter()
        self.said = threading.Event()
        self.timer = threading.Timer(1.0, self._compiling)
        if not quiet:
            self.timer.start()

    def _compiling(self):
        self.said.set()
        print(
            "compiling the training step (XLA; later runs read it from the cache) ...",
            file=sys.stderr,
            flush=True,
        )

    def __call__(self, name: str, iteration: int, rmse: float):
        if INTERRUPTED.is_set():  # a Ctrl-C that an exception-dropping callback ate
            raise KeyboardInterrupt
        if self.quiet:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.timer.cancel()
            if self.said.is_set():
                print(
                    f"compiled and ran the first chunk in "
                    f"{time.perf_counter() - self.start:.1f} s",
                    file=sys.stderr,
                )
            from onn_jax._src.interrupts import sigint_after

            total = sum(b for _, b in self.stages)
            with sigint_after():  # a Ctrl-C inside tqdm's __init__ half-builds it
                self.bar = tqdm(
                    total=total, desc=self.label, unit="it", file=sys.stderr
                )
            # A resumed run starts part way: the stages before this one count as
            # spent, and this one's share of the iterations so far as its own.
            names = [n for n, _ in self.stages]
            self.stage = names.index(name) if name in names else 0
            before = sum(b for _, b in self.stages[: self.stage])
            self.spent = max(iteration - before, 0)
            self.iterations = iteration
            self._say(name, rmse)
            self.bar.update(before + self.spent)
            return
        done = iteration - self.iterations
        self.iterations = iteration
        # Move on to this chunk's stage, past the budget of stages that stopped early.
        while self.stage < len(self.stages) - 1 and (
            self.stages[self.stage][0] != name
            or self.spent >= self.stages[self.stage][1]
        ):
            self.bar.update(max(self.stages[self.stage][1] - self.spent, 0))
            self.stage, self.spent = self.stage + 1, 0
        self.spent += done
        self._say(name, rmse)
        self.bar.update(done)

    def _say(self, name: str, rmse: float):
        self.bar.set_postfix_str(
            f"{name}: best RMSE {rmse:.4f} rad, {self.iterations} iterations"
        )

    def close(self, finished: bool = False):
        """End the bar; ``finished``: training returned, so the stages it did not
        need (it met its target) are passed over and the bar ends at 100%."""
        self.timer.cancel()
        if self.bar is not None:
            if finished:
                self.bar.update(self.bar.total - self.bar.n)
            self.bar.close()
            self.bar = None

"""Config fields written once: a dataclass field carries its help and what it accepts,
and the checks and the command line's options are read from it.

No JAX here: the command line builds its options from these, and ``--help`` should
not wait for JAX.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

# The largest count any option takes: past it a size overflows C's int on the way to
# XLA (and no machine holds that much).
MAX_COUNT = 2**31 - 1


def field(
    default, help, *, flag=None, choices=None, low=None, above=None, high=None, **cli
):
    """A config field with its one-line ``help`` and what it accepts (``choices``,
    ``>= low``, ``> above``, ``<= high``; an integer at most :data:`MAX_COUNT`):
    :func:`check_all` checks those, and the command line makes the option ``flag`` of
    them (:func:`options`), with ``cli`` passed on to argparse (``metavar``)."""
    meta = dict(
        help=help, flag=flag, choices=choices, low=low, above=above, high=high, cli=cli
    )
    return dataclasses.field(default=default, metadata=meta)


def range_text(low=None, above=None, high=None, integer=False) -> str:
    """What a number must be, in words: ``a positive integer``, ``in [0, 2]``, ..."""
    if integer and low == 1 and high is None:
        return "a positive integer"

    def text(v):
        return str(int(v)) if integer else f"{v:g}"

    lo = f"[{text(low)}" if low is not None else None
    lo = f"({text(above)}" if lo is None and above is not None else lo
    if lo is not None and high is not None:
        return f"in {lo}, {text(high)}]"
    if high is not None:
        return f"<= {text(high)}"
    if above == 0:
        return "positive"
    return f">= {text(low)}" if above is None else f"> {text(above)}"


def check(f: dataclasses.Field, value) -> None:
    """Raise ValueError unless ``value`` is what field ``f``'s metadata accepts (None
    passes where it is the default)."""
    meta = f.metadata
    if value is None and f.default is None:
        return
    if meta.get("choices"):
        if value not in meta["choices"]:
            *rest, last = (repr(c) for c in meta["choices"])
            raise ValueError(
                f"{f.name} must be {', '.join(rest)} or {last}, got {value!r}"
            )
        return
    low, above, high = meta.get("low"), meta.get("above"), meta.get("high")
    if low is None and above is None and high is None:
        return
    integer = f.type.startswith("int")
    if integer and high is None:
        high = MAX_COUNT
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (not integer or int(value) == value)
    ok = ok and (low is None or value >= low) and (above is None or value > above)
    ok = ok and (high is None or value <= high)
    if not ok:
        what = range_text(low, above, meta.get("high"), integer)
        if integer and what != "a positive integer":
            what = f"an integer {what}"
        none = " or None" if f.default is None else ""
        raise ValueError(f"{f.name} must be {what}{none}, got {value!r}")


def check_all(config) -> None:
    """:func:`check` every field of the dataclass instance ``config``."""
    for f in dataclasses.fields(config):
        check(f, getattr(config, f.name))


def options(cls, names=None) -> list[tuple[str, dataclasses.Field]]:
    """``(flag, field)`` of every field of the dataclass ``cls`` that the command
    line offers, in the order of the class (``names``: only these fields)."""
    return [
        (f.metadata["flag"], f)
        for f in dataclasses.fields(cls)
        if f.metadata.get("flag") and (names is None or f.name in names)
    ]

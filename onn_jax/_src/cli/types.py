"""The command line's argparse types: each checks a value's range and says what it
takes, so that a bad option ends in one line that names it (exit status 2). No JAX."""

from __future__ import annotations

import argparse
import math

from onn_jax._src.cli.commands import MAX_SEED
from onn_jax._src.fields import MAX_COUNT


def number(kind=float, *, low=None, high=None, above=None):
    """An argparse type: a finite ``kind`` within ``[low, high]`` (or ``> above``);
    an integer at most :data:`fields.MAX_COUNT` unless ``high`` says otherwise."""
    if kind is int and high is None:
        high = MAX_COUNT

    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            name = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {name}, got {text!r}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if above is not None and not value > above:
            raise argparse.ArgumentTypeError(f"must be > {above}, got {text}")
        if low is not None and value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be <= {high}, got {text}")
        return value

    return parse


POSITIVE_INT = number(int, low=1)
COUNT = number(int, low=0)
SEED = number(int, low=0, high=MAX_SEED)
POSITIVE = number(float, above=0)
NON_NEGATIVE = number(float, low=0)
FINITE = number(float)
# PSO's coefficients where they mean something: an inertia of 1 or more never lets a
# velocity decay; past 4 an attraction overshoots its target by more than three times
# the distance; a natural-gradient weight of 2 Gauss-Newton steps lands as far past
# the local quadratic's minimum as it started, and more climbs.
INERTIA = number(float, low=0, high=1)
ACCELERATION = number(float, low=0, high=4)
NG_WEIGHT = number(float, low=0, high=2)


def stage_list(text: str) -> tuple[tuple[str, int], ...]:
    """``--stages NAME:ITERATIONS,...``."""
    stages = []
    for item in text.split(","):
        name, _, iters = item.partition(":")
        if not iters.strip().isdigit():
            raise argparse.ArgumentTypeError(
                "items are NAME:ITERATIONS (bias, neurons, coupling or all), got "
                f"{item!r}"
            )
        if int(iters) > MAX_COUNT:
            raise argparse.ArgumentTypeError(
                f"{name.strip()}: at most {MAX_COUNT} iterations a stage, got {iters}"
            )
        stages.append((name.strip(), int(iters)))
    return tuple(stages)


def neurons(text: str):
    """``--neurons``: a positive integer or ``auto``."""
    if text == "auto":
        return text
    return POSITIVE_INT(text)

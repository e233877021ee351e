"""Text -> value parsers of command-line options (``type=`` of ``argparse``), each refusing a bad
value in one line (``argparse.ArgumentTypeError``, which the parser prints as ``t6d bench: error:
argument --seeds: ...``) before any work. They sit in the lowest layer, torch-free, so the options a
type declares in any layer (a scene kind's ``--clutter-objects``, ``benchmark.scenarios``) and the
verbs of ``cli`` parse with the same functions."""

from __future__ import annotations

import argparse
import math


def int_range(lo: int | None = None, hi: int | None = None):
    """An ``int`` type accepting ``lo <= value < hi`` (either bound None = open)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}") from None
        if (lo is not None and value < lo) or (hi is not None and value >= hi):
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo if lo is not None else '-inf'}, "
                                             f"{hi if hi is not None else 'inf'}), found {value}")
        return value

    parse.__name__ = "integer"  # argparse names the type in its messages
    return parse


positive_int = int_range(1)
non_negative_int = int_range(0)


def positive_float(text: str) -> float:
    """A finite ``float`` > 0 (a rate, a period)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, found {text!r}")
    return value

def finite_float(lo: float | None = None):
    """A finite ``float`` type accepting ``value >= lo`` (None: any finite value)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
        if not math.isfinite(value) or (lo is not None and value < lo):
            raise argparse.ArgumentTypeError(f"expected a finite number{f' >= {lo:g}' if lo is not None else ''}, "
                                             f"found {text!r}")
        return value

    parse.__name__ = "number"
    return parse

def int_pair(lo: int, hi: int):
    """A ``MIN,MAX`` type of two integers with ``lo <= MIN <= MAX <= hi`` (``--clutter-objects 4,8``;
    one integer N means N,N)."""

    def parse(text: str) -> tuple[int, int]:
        parts = [p.strip() for p in text.split(",")]
        try:
            values = [int(p) for p in parts]
        except ValueError:
            values = []
        if len(values) == 1:
            values *= 2
        if len(values) != 2:
            raise argparse.ArgumentTypeError(f"expected MIN,MAX (two integers), found {text!r}")
        a, b = values
        if not lo <= a <= b <= hi:
            raise argparse.ArgumentTypeError(f"expected {lo} <= MIN <= MAX <= {hi}, found {text!r}")
        return a, b

    parse.__name__ = "MIN,MAX"
    return parse

__all__ = ["finite_float", "int_pair", "int_range", "non_negative_int", "positive_float", "positive_int"]


def positive_floats(text: str) -> tuple[float, ...]:
    """A comma-separated list of finite numbers > 0 (``--clearance 5,10,20``), in the order given,
    each once."""
    values = []
    for part in text.split(","):
        try:
            value = positive_float(part.strip())
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"expected numbers > 0 separated by commas, found {text!r}") from None
        if value not in values:
            values.append(value)
    return tuple(values)


positive_floats.__name__ = "numbers"

"""Argument types shared by the ``terrain-jump`` subcommands (argparse ``type=``)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def positive_float(text: str) -> float:
    """A finite number > 0 (heights, times)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def int_in_range(low: int, high: int, *, zero_means: str = "") -> Callable[[str], int]:
    """An integer in [low, high]; with ``zero_means``, 0 is accepted too and the
    message says what it stands for (e.g. "the node's default")."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if zero_means and value == 0:
            return value
        if not low <= value <= high:
            extra = f" (0: {zero_means})" if zero_means else ""
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}]{extra}, got {value}")
        return value

    return parse

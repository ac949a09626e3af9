"""What the command lines share: argparse types whose errors name what is valid, and the one way
problems are printed."""
from __future__ import annotations

import argparse
import math
import sys

from .errors import Problems


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1 (its error names what is valid)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: valid is a whole number >= 1") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value}: valid is a whole number >= 1")
    return value


def finite_float(text: str) -> float:
    """An argparse type: a finite number (NaN and infinity are not a value given, nor a default)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: valid is a finite number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text}: valid is a finite number (not NaN or infinity)")
    return value


def positive_factor(text: str) -> float:
    """An argparse type: a finite number > 0 (a real-time factor)."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text}: valid is a factor > 0 (1: real time, 10: ten times faster)")
    return value


def print_problems(problems: Problems) -> None:
    for line in problems.errors:
        print(f"error: {line}", file=sys.stderr)
    for line in problems.warnings:
        print(f"warning: {line}", file=sys.stderr)

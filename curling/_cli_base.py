"""Shared pieces of the ``curling`` command: the reported error and the argument types."""
from __future__ import annotations

import argparse
import math

__all__ = ["CliError"]


class CliError(Exception):
    """An error reported to the user as ``curling <command>: error: <message>``.

    Parameters
    ----------
    message : str
    status : int
        Exit status (2: invalid arguments, 1: failure while running).
    """

    def __init__(self, message, status=2):
        super().__init__(message)
        self.status = status


def _positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def _seed(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def _print_files(files, seconds):
    """The closing summary of a command that writes files."""
    print("  files written:")
    for f in files:
        print(f"    {f}")
    print(f"  done in {seconds:.2f} s")

"""The command-line parsing shared by the three commands (``run_trajectory.py``,
``solve_ik.py``, ``reachability.py``).

Vector values may start with a minus sign (``--end -0.1,0,0.9``): :class:`Parser` joins them
to their flag (:func:`split_negative_values`) before argparse sees them, and its errors are
one ``error: ...`` line on stderr with exit code 2, never a usage dump or a traceback.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Iterable, Sequence

# A value that starts with a minus sign but is no flag: -1, -.5, -1e-3, -0.1,0,0.9, -inf
_NEGATIVE_VALUE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


def split_negative_values(argv: Sequence[str], flags: Iterable[str]) -> list[str]:
    """Join ``--flag -1,2,3`` into ``--flag=-1,2,3`` for the given value-taking flags.

    argparse reads a token that starts with ``-`` as a flag unless it is a plain negative
    number, so ``--end -0.1,0,0.9`` fails with "expected one argument". This pre-pass
    rewrites such pairs (only when the value looks like a number: a digit, ``.digit``,
    ``inf`` or ``nan`` after the minus sign) and leaves everything after ``--`` alone.

    Args:
        argv: The arguments, without the program name.
        flags: Option strings that take one value (e.g. :func:`value_flags` of a parser).

    Returns:
        A new argument list.
    """
    flags = set(flags)
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token == "--":
            out.extend(argv[i:])
            break
        if (token in flags and i + 1 < len(argv)
                and _NEGATIVE_VALUE.match(argv[i + 1]) is not None):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def value_flags(parser: argparse.ArgumentParser) -> list[str]:
    """The option strings of ``parser`` that take exactly one value."""
    return [flag for action in parser._actions if action.nargs is None
            for flag in action.option_strings]


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, and whose value-taking flags accept
    values that start with a minus sign (``--q0 -0.5,1,0``, see :func:`split_negative_values`)."""

    def parse_known_args(self, args=None, namespace=None):
        # parse_args goes through here too, so every caller gets the negative values joined
        args = sys.argv[1:] if args is None else list(args)
        return super().parse_known_args(split_negative_values(args, value_flags(self)),
                                        namespace)

    def error(self, message):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def number_vector(text: str, size: int | None, name: str) -> tuple[float, ...]:
    """Parse a command-line value of comma-separated finite numbers.

    Shared by the scripts' parsers (run_trajectory.py, solve_ik.py, reachability.py).

    Args:
        text: The value as given, e.g. ``"0.5,-0.1,0.3"``.
        size: How many numbers it must hold; ``None`` for any number.
        name: What the value is, for the message (e.g. ``"a point x,y,z [m]"``).

    Returns:
        The numbers (units as the option says).

    Raises:
        argparse.ArgumentTypeError: A part is not a number, there are not ``size`` of
            them, or one is not finite.
    """
    count = "" if size is None else f"{size} "
    try:
        values = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} must be {count}comma-separated numbers, "
                                         f"got {text!r}") from None
    if (size is not None and len(values) != size) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{name} must be {count}finite comma-separated "
                                         f"numbers, got {text!r}")
    return values


def vector_type(size: int | None, name: str):
    """An argparse ``type`` that parses :func:`number_vector` ``(text, size, name)``."""
    def parse(text):
        return number_vector(text, size, name)
    return parse




def finite_number(text: str) -> float:
    """An argparse ``type``: one finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_number(text: str) -> float:
    """An argparse ``type``: one finite number > 0."""
    try:
        value = finite_number(text)
    except argparse.ArgumentTypeError:
        value = math.nan
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def integer_at_least(minimum: int):
    """An argparse ``type``: an integer >= ``minimum`` (e.g. 1 for a count of workers)."""
    what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value
    return parse

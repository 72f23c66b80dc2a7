"""Compile a robot file (DH table, TOML) to URDF.

Usage::

    python scripts/build_urdf.py robots/cobot7.toml            # writes robots/cobot7.urdf
    python scripts/build_urdf.py robots/cobot7.toml -o out.urdf

The whole file is validated before anything is written, so a malformed robot file leaves an
existing output untouched. Errors are reported as one ``error: ...`` line on stderr with
exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from projik.errors import ProjikError
from projik.model.description import load_description
from projik.model.urdf import write_urdf

EXIT_ERROR = 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="build_urdf.py", description="Compile a robot file (DH table, TOML) to URDF.")
    parser.add_argument("robot_file", type=Path, help="robot file (.toml)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output URDF (default: beside the input, with the .urdf suffix)")
    return parser


def _report(message: str) -> int:
    # One line, whatever the message holds (TOML parse errors may quote the source).
    print("error: " + " ".join(str(message).split()), file=sys.stderr)
    return EXIT_ERROR


def main(argv: list[str] | None = None) -> int:
    """Run the script; returns the exit code (0 on success, 2 on any error)."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # argparse has already printed its usage and message
        return 0 if exc.code in (0, None) else EXIT_ERROR
    output = args.output or args.robot_file.with_suffix(".urdf")
    if output.resolve() == args.robot_file.resolve():
        return _report(f"{output}: output would overwrite the robot file")
    try:
        description = load_description(args.robot_file)
        write_urdf(description, output)
    except ProjikError as exc:
        return _report(str(exc))
    except OSError as exc:
        return _report(f"{output}: cannot write: {exc.strerror or exc}")
    print(f"wrote {output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

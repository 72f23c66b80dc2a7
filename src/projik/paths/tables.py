"""A table of numbers in a CSV file: the one reading of the files projik accepts.

Waypoint files (:func:`~projik.paths.waypoints.load_waypoints`) and targets files
(:func:`~projik.paths.targetfiles.read_targets`) follow the same conventions, read here by
:func:`read_table`:

- UTF-8 text, with or without a byte order mark; lines end in ``\\n`` or ``\\r\\n``;
- lines that are blank (spaces only) or whose first character other than a space is ``#``
  are skipped, wherever they are;
- the first other line is the header: the column names, in any order, in any case
  (``X`` is ``x``), with spaces around them allowed;
- every other line is a row with one cell per column, each a decimal number such as
  ``0.5``, ``-3``, ``1e-3`` or ``.25`` (spaces around it allowed, double quotes too);
- a :class:`TableFormat` says which columns are required and which come in groups, all of
  a group or none (a quaternion ``qw,qx,qy,qz``).

Whatever the format does not define is refused, never skipped: an unknown or misspelt
column, a column given twice, part of a group, a row with too many or too few cells, an
empty cell, a cell that is not a number, ``nan``, ``inf``, a number beyond the range of a
float64 (``1e400``), a byte that is not UTF-8, a file larger than :data:`MAX_FILE_BYTES`
or a cell longer than :data:`MAX_CELL_CHARS`. The error is a
:class:`~projik.errors.PathFileError` that names the file, the line and the column, and
says what was expected.
"""

from __future__ import annotations

import csv
import difflib
import math
import re
from array import array
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import PathFileError

#: Largest file read [bytes] (64 MiB, some 500,000 rows of seven numbers); split larger ones.
MAX_FILE_BYTES = 64 * 2**20
#: Longest cell [characters], spaces around it excluded; a float64 in full needs 24.
MAX_CELL_CHARS = 100

_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_BAD_BYTE = re.compile("[\udc80-\udcff]")  # a byte that is not UTF-8, as decoded below
_COUNT = {1: "one", 2: "two", 3: "three", 4: "four"}


@dataclass(frozen=True)
class TableFormat:
    """The columns of one kind of file.

    Attributes:
        kind: What the file is, for messages ("a waypoint file").
        required: Columns every file has.
        groups: Optional columns, in groups that come whole or not at all (a group of one
            is an optional column).
        group_names: What each group is, for messages ("a quaternion").
        exclusive: Whether at most one of the groups may be given (one orientation).
        row: What a row is, for messages ("waypoint").
        min_rows: Fewest rows a file has.
    """

    kind: str
    required: tuple[str, ...]
    groups: tuple[tuple[str, ...], ...] = ()
    group_names: tuple[str, ...] = ()
    exclusive: bool = False
    row: str = "row"
    min_rows: int = 1

    @property
    def columns(self) -> tuple[str, ...]:
        """Every column the format knows, required first."""
        return self.required + tuple(c for g in self.groups for c in g)

    def describe(self) -> str:
        """The columns in words: ``x,y,z and optionally qw,qx,qy,qz and t``."""
        joiner = " or " if self.exclusive else " and "
        optional = joiner.join(",".join(g) for g in self.groups)
        return ",".join(self.required) + (f" and optionally {optional}" if optional else "")


@dataclass(frozen=True)
class Table:
    """The numbers of a file read by :func:`read_table`.

    Attributes:
        path: The file.
        columns: The header's names, lower case, in the file's order.
        values: The cells, (rows, columns), all finite, read-only.
        lines: The 1-based line of each row.
        header_line: The header's line.
    """

    path: str
    columns: tuple[str, ...]
    values: np.ndarray
    lines: tuple[int, ...]
    header_line: int

    def has(self, *names: str) -> bool:
        """Whether the file has every one of ``names``."""
        return all(n in self.columns for n in names)

    def column(self, *names: str) -> np.ndarray:
        """The cells of ``names``: (rows,) for one name, (rows, len(names)) for more."""
        index = [self.columns.index(n) for n in names]
        return self.values[:, index[0]] if len(index) == 1 else self.values[:, index]


def read_table(path, table_format: TableFormat) -> Table:
    """Read a CSV file of numbers with the columns of ``table_format``.

    Args:
        path: The file.
        table_format: Its columns.

    Raises:
        PathFileError: The file cannot be read, or breaks a convention of the module
            docstring; the message names the file, the line and the column.
    """
    file = Path(path)
    text = _read_text(file)
    lines = _lines(file, text)
    header = next(lines, None)
    if header is None:
        raise PathFileError(file, f"the file is empty: expected a header; "
                                  f"{table_format.kind} has the columns "
                                  f"{table_format.describe()}", line=1)
    header_line, names = header
    columns = _header(file, header_line, names, table_format)
    quick = _plain_rows(text, header_line, len(columns))
    values, numbers = quick if quick is not None else (array("d"), [])
    for number, cells in lines if quick is None else ():
        _row(file, number, cells, columns, values)
        numbers.append(number)
    if len(numbers) < table_format.min_rows:
        least = table_format.min_rows
        raise PathFileError(file, f"{table_format.kind} needs at least "
                                  f"{_COUNT.get(least, least)} {table_format.row}s, found "
                                  f"{len(numbers)}",
                            line=numbers[-1] if numbers else header_line)
    table = np.frombuffer(values, dtype=float).reshape(len(numbers), len(columns)).copy()
    table.flags.writeable = False
    return Table(str(file), columns, table, tuple(numbers), header_line)


def _plain_rows(text: str, header_line: int, count: int) -> tuple[array, list[int]] | None:
    """The rows after the header when they are plain: ``count`` decimal numbers between
    commas on each line, only spaces or tabs around them, finite and within the cell
    length, the other lines blank: their values and line numbers, read together; ``None``
    otherwise, for the rows to be read one by one, with their errors. (On these characters
    ``float`` reads what the row reader does: the decimal numbers only.)"""
    parts = text.split("\n", header_line)
    body = parts[header_line] if len(parts) > header_line else ""
    if _NOT_PLAIN.search(body):
        return None
    kept, numbers = [], []
    for number, line in enumerate(body.split("\n"), start=header_line + 1):
        if line.strip():
            if line.count(",") != count - 1:
                return None
            kept.append(line)
            numbers.append(number)
    cells = ",".join(kept).split(",") if kept else []
    if cells and max(map(len, cells)) > MAX_CELL_CHARS:
        return None
    try:
        values = array("d", map(float, cells))
    except ValueError:
        return None
    if not np.isfinite(np.frombuffer(values, dtype=float)).all():
        return None
    return values, numbers


#: A character outside the plain rows of :func:`_plain_rows`.
_NOT_PLAIN = re.compile(r"[^0-9.eE+\- \t,\r\n]")


def _read_text(file: Path) -> str:
    """The file's text, bytes that are not UTF-8 as lone surrogates (found per cell)."""
    try:
        if file.is_file() and file.stat().st_size > MAX_FILE_BYTES:
            raise PathFileError(file, f"the file has {file.stat().st_size} bytes, more than "
                                      f"the {MAX_FILE_BYTES} a table file may have")
        with file.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise PathFileError(file, "no such file") from None
    except OSError as exc:
        raise PathFileError(file, f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise PathFileError(file, f"the file has more than the {MAX_FILE_BYTES} bytes a "
                                  "table file may have")
    return data.decode("utf-8", errors="surrogateescape").removeprefix("\ufeff")


def _lines(file: Path, text: str):
    """``(line number, stripped cells)`` of the lines that are neither blank nor comments."""
    for number, line in enumerate(text.split("\n"), start=1):
        line = line.removesuffix("\r")
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            if _BAD_BYTE.search(line):
                raise PathFileError(file, f"not UTF-8 text ({_byte(line)})", line=number)
            continue
        if '"' in line:
            try:
                cells = next(csv.reader([line], strict=True))
            except csv.Error as exc:
                raise PathFileError(file, f"cannot read the quoted cells: {exc} (expected "
                                          f"numbers, each quote closed on its line, cells "
                                          f"of at most {MAX_CELL_CHARS} characters)",
                                    line=number) from None
        else:
            cells = line.split(",")
        yield number, [c.strip() for c in cells]


def _byte(text: str) -> str:
    code = ord(_BAD_BYTE.search(text).group()) - 0xDC00
    return f"byte 0x{code:02x}"


def _check_cell(file, number: int, column: str | None, cell: str) -> None:
    """A cell's length and encoding (``column`` ``None`` in the header)."""
    if len(cell) > MAX_CELL_CHARS:
        raise PathFileError(file, f"a cell of {len(cell)} characters, longer than the "
                                  f"{MAX_CELL_CHARS} a cell may have", line=number,
                            column=column)
    if _BAD_BYTE.search(cell):
        raise PathFileError(file, f"not UTF-8 text ({_byte(cell)})", line=number,
                            column=column)


def _header(file, line: int, names: list[str], fmt: TableFormat) -> tuple[str, ...]:
    """The header's names, checked against the format."""
    columns: list[str] = []
    expected = f"{fmt.kind} has the columns {fmt.describe()}"
    for position, name in enumerate(names, start=1):
        _check_cell(file, line, None, name)
        name = name.lower()
        if not name:
            raise PathFileError(file, f"the header's cell {position} is empty (a comma too "
                                      f"many?); {expected}", line=line)
        if name in columns:
            raise PathFileError(file, "column given twice", line=line, column=name)
        if name not in fmt.columns:
            close = difflib.get_close_matches(name, fmt.columns, n=1, cutoff=0.5)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise PathFileError(file, f"unknown column{hint}; {expected}", line=line,
                                column=name)
        columns.append(name)
    missing = [c for c in fmt.required if c not in columns]
    if missing:
        raise PathFileError(file, f"missing: {expected}", line=line,
                            column=",".join(missing))
    given = []
    for group, what in zip(fmt.groups, fmt.group_names or fmt.groups, strict=True):
        present = [c for c in group if c in columns]
        if present and len(present) < len(group):
            count = _COUNT.get(len(group), str(len(group)))
            raise PathFileError(file, f"missing: {what} needs all {count} of "
                                      f"{','.join(group)}", line=line,
                                column=",".join(c for c in group if c not in columns))
        if present:
            given.append(group)
    if fmt.exclusive and len(given) > 1:
        raise PathFileError(file, "give one of " + " or ".join(",".join(g) for g in given)
                            + ", not both", line=line,
                            column=",".join(c for g in given for c in g))
    return tuple(columns)


def _row(file, number: int, cells: list[str], columns: tuple[str, ...], out: array) -> None:
    """Append a row's numbers to ``out``; a bad cell names its line and column."""
    for index, cell in enumerate(cells):  # a bad byte first: it may hide a comma
        if _BAD_BYTE.search(cell):
            raise PathFileError(file, f"not UTF-8 text ({_byte(cell)})", line=number,
                                column=columns[index] if index < len(columns) else None)
    if len(cells) != len(columns):
        raise PathFileError(file, f"expected {len(columns)} cells ({','.join(columns)}), got "
                                  f"{len(cells)}", line=number)
    for name, cell in zip(columns, cells, strict=True):
        _check_cell(file, number, name, cell)
        if not cell:
            raise PathFileError(file, "empty cell: expected a number", line=number,
                                column=name)
        if _NUMBER.fullmatch(cell) is None:
            problem = ("must be a finite number" if _NOT_FINITE.fullmatch(cell)
                       else "not a number (expected a decimal number such as -0.25 or 1e-3)")
            raise PathFileError(file, f"{problem}, got {cell!r}", line=number, column=name)
        value = float(cell)
        if not math.isfinite(value):
            raise PathFileError(file, f"must be a finite number, got {cell!r}: beyond the "
                                      "range of a float64 (about 1.8e308)", line=number,
                                column=name)
        out.append(value)


__all__ = ["MAX_CELL_CHARS", "MAX_FILE_BYTES", "Table", "TableFormat", "read_table"]

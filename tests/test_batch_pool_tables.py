"""The rows of a batch's targets file read together (plain rows) give what the rows read
one by one give: the same values to the bit and the same line numbers, and a row that is
not plain is read one by one, with its error."""

from __future__ import annotations

import numpy as np
import pytest

from projik.errors import PathFileError
from projik.paths.tables import read_table
from projik.paths.targetfiles import TARGETS_FORMAT

ROWS = ["0.4,-0.1,0.5", " 1e-3 ,\t.25, -3", "+0.125,4.,-2.5E-2", "", "   ",
        "0.30000000000000004,1,2"]


@pytest.mark.parametrize("ending", ["\n", "\r\n"])
def test_plain_rows_read_as_one_by_one(tmp_path, ending):
    plain = tmp_path / "plain.csv"
    plain.write_text(ending.join(["x,y,z", *ROWS]) + ending, newline="")
    one_by_one = tmp_path / "comment.csv"  # a comment after the header: row by row
    one_by_one.write_text(ending.join(["x,y,z", *ROWS, "# end"]) + ending, newline="")
    a, b = read_table(plain, TARGETS_FORMAT), read_table(one_by_one, TARGETS_FORMAT)
    assert a.values.tobytes() == b.values.tobytes() and a.lines == b.lines == (2, 3, 4, 7)
    assert a.columns == b.columns and not a.values.flags.writeable
    assert np.array_equal(a.values[1], [1e-3, 0.25, -3.0])


@pytest.mark.parametrize("row, words", [
    ("1e400,0,0", "beyond the range of a float64"), ("nan,0,0", "must be a finite number"),
    ("0,0", "expected 3 cells"), ("0,,0", "empty cell"), ("1-2,0,0", "not a number"),
    ("0,0,0,0", "expected 3 cells"), ("0," + "1" * 101 + ",0", "longer than"),
    ("0,1_0,0", "not a number"), ("0,0x1,0", "not a number"),
])
def test_a_row_that_is_not_plain_has_its_error(tmp_path, row, words):
    path = tmp_path / "targets.csv"
    path.write_text(f"x,y,z\n0,0,0\n{row}\n")
    with pytest.raises(PathFileError, match=words) as caught:
        read_table(path, TARGETS_FORMAT)
    assert "targets.csv:3: " in str(caught.value)

"""scripts/count_instructions.py: its argument errors (the counting itself needs valgrind,
which CI does not install; the README quotes its output)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from dh_models import REPO

SCRIPT = REPO / "scripts" / "count_instructions.py"


@pytest.mark.parametrize("args, fragment", [
    (["bogus-case"], "unknown case 'bogus-case'"),
    (["--steps", "0"], "--steps"),
    (["--steps", "many"], "--steps"),
])
def test_bad_arguments_give_one_error_line(args, fragment):
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and fragment in lines[0]
    assert "Traceback" not in out.stderr

"""scripts/count_instructions.py: its argument errors (the counting itself needs valgrind,
which CI does not install; the README quotes its output), and, where a C compiler and the
valgrind header are there, its child run outside valgrind (the client requests are then
no-ops): every case runs, and the collection bracket around Tracker.run's loop holds."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from dh_models import REPO

SCRIPT = REPO / "scripts" / "count_instructions.py"
CASES = ["cobot7-velocity-identity", "cobot7-acceleration-mass", "panda-velocity-identity",
         "cobot7-step-api", "cobot7-velocity-identity-soft", "cobot7-acceleration-mass-soft",
         "panda-turning", "cobot7-velocity-identity-hard", "cobot7-acceleration-mass-hard",
         "cobot7-velocity-identity-saturated"]


@pytest.mark.parametrize("args, fragment", [
    (["bogus-case"], "unknown case 'bogus-case'"),
    (["cobot7-step-api", "panda-turnin"], "unknown case 'panda-turnin'"),
    (["cobot7-velocity-identity-soft", "soft"], "unknown case 'soft'"),
    (["--steps", "0"], "--steps"),
    (["--steps", "many"], "--steps"),
])
def test_bad_arguments_give_one_error_line(args, fragment):
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and fragment in lines[0]
    assert "Traceback" not in out.stderr
    assert out.stdout == ""  # refused before any valgrind run


def test_unknown_case_lists_every_case():
    out = subprocess.run([sys.executable, str(SCRIPT), "bogus"], capture_output=True,
                         text=True)
    assert out.returncode == 2
    assert out.stderr.strip().endswith("choose from " + ", ".join(CASES))


def _header() -> bool:
    return any(Path(d, "valgrind", "callgrind.h").is_file()
               for d in ("/usr/include", "/usr/local/include"))


@pytest.mark.skipif(shutil.which("cc") is None or not _header(),
                    reason="needs a C compiler and valgrind/callgrind.h")
@pytest.mark.parametrize("case", CASES)
def test_child_runs_every_case_and_the_bracket_holds(case, tmp_path):
    source, helper = tmp_path / "toggle.c", tmp_path / "libtoggle.so"
    source.write_text(
        "#include <valgrind/callgrind.h>\n"
        "void projik_toggle_collect(void) { CALLGRIND_TOGGLE_COLLECT; }\n")
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(helper), str(source)],
                   check=True)
    out = subprocess.run([sys.executable, str(SCRIPT), "--child", case, "20", str(helper)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr  # else: the bracket did not hold
    words = out.stdout.split()
    assert words[2] == "ERROR" and words[4] == "ORIENTATION"
    if case.endswith(("-hard", "-saturated")):  # a 20 ms line is too fast for the limits:
        # it is slowed
        assert words[0] == "STEPS" and int(words[1]) > 20
    else:
        assert words[:2] == ["STEPS", "20"]
    assert float(words[3]) <= 1e-12  # both projections: exact
    orientation = float(words[5])
    if case.startswith("panda"):
        assert orientation <= 1e-12
    else:
        assert orientation != orientation  # nan: the position task has none

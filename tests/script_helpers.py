"""What the tests of the command-line scripts share: the scripts' paths, a script loaded as
a module, and a script's entry point run in-process down to its one error line."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

from dh_models import REPO

RUN_TRAJECTORY = REPO / "scripts" / "run_trajectory.py"


def load_script(path: Path, name: str) -> ModuleType:
    """The script at ``path`` executed as a module called ``name`` (its ``main`` not run)."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def error_line(main, argv, capsys) -> str:
    """Run a script's ``main(argv)`` in-process and return its single stderr line.

    argparse errors leave through ``SystemExit(2)``; either way the exit code must be 2 and
    stderr exactly one ``error: ...`` line (no traceback, no usage dump).
    """
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def run_trajectory(*args, cwd, timeout: float = 300) -> subprocess.CompletedProcess:
    """``scripts/run_trajectory.py ARGS`` in a subprocess from ``cwd``, output captured."""
    return subprocess.run([sys.executable, str(RUN_TRAJECTORY), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)

"""What users read points only inside the project: the README, the CHANGELOG, docs/*.md,
the robot files, the scripts (source and --help) and the package's modules never name a file
outside the repository (the paper's reading lives in docs/paper-notes.md) nor an issue
tracker number; the manual reads as a manual, not a lab notebook (no commits, sessions or
numbered runs); the links resolve; the README is a short front door whose two commands set
up a fresh machine; the docs' Python examples run; every module has its API page and the
Sphinx site builds with warnings as errors; the project carries its license."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((REPO / "scripts").glob("*.py"))
PAGES = [REPO / "README.md", REPO / "CHANGELOG.md", *sorted((REPO / "docs").glob("*.md"))]
README_MAX_LINES = 250
#: The two commands of the README's Quickstart: a fresh machine runs the main job, then the tests.
QUICKSTART = [
    "python3 -m venv .venv && .venv/bin/pip install . && "
    ".venv/bin/python scripts/run_trajectory.py --traj linear",
    '.venv/bin/pip install ".[dev]" && .venv/bin/python -m pytest -q',
]
#: Text that points outside the repository or to an issue tracker.
FORBIDDEN = {
    "NOTES.md": re.compile(r"(?<![\w-])NOTES\.md"),
    "shared/": re.compile(r"\bshared/"),
    "seed-paper.md": re.compile(r"seed-paper\.md"),
    "issue N": re.compile(r"\bissues? #?\d", re.IGNORECASE),
}
#: What a lab notebook says and a manual does not (the README, the CHANGELOG, docs/*.md and
#: the scripts' --help).
NOTEBOOK = {
    "commit": re.compile(r"\bcommit", re.IGNORECASE),
    "session": re.compile(r"\bsessions?\b", re.IGNORECASE),
    "numbered run": re.compile(r"\bruns? (?:\d|#)|\b(?:the|a|an) (?:run|code) before\b",
                               re.IGNORECASE),
    "hash": re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b"),
}


def _offences(name: str, text: str, patterns: dict = FORBIDDEN) -> list[str]:
    found = []
    for number, line in enumerate(text.splitlines(), start=1):
        for what, pattern in patterns.items():
            if pattern.search(line):
                found.append(f"{name}:{number}: {what}: {line.strip()[:100]}")
    return found


def _files() -> list[Path]:
    files = [*PAGES, REPO / "docs" / "conf.py", *sorted((REPO / "docs" / "api").glob("*.rst")),
             *sorted((REPO / "src" / "projik").rglob("*.py")),
             *sorted((REPO / "robots").glob("*.toml")), *SCRIPTS]
    assert len(files) > 10
    return files


def test_the_patterns_catch_what_they_must():
    text = ("see NOTES.md\n../shared/paper\nthe targets of issue 5\nIssue 12 says\n"
            "docs/paper-notes.md is fine\na shared machine is fine\nissues are fine\n")
    assert [line.split(": ")[1] for line in _offences("x", text)] == [
        "NOTES.md", "shared/", "issue N", "issue N"]
    text = ("measured at commit 38b9558\nin this session\nruns 1 and 3\nthe run before gave\n"
            "a shared VM, 2 cores, 5000 steps, 19 runs\ndecade 1234567 cafe\n")
    assert [line.split(": ")[1] for line in _offences("x", text, NOTEBOOK)] == [
        "commit", "hash", "session", "numbered run", "numbered run"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_manual_is_no_lab_notebook(page):
    offences = _offences(page.name, page.read_text("utf-8"), NOTEBOOK)
    assert not offences, "say what holds, not when it was measured:\n" + "\n".join(offences)


def test_no_reference_outside_the_project_in_files():
    offences = [o for path in _files()
                for o in _offences(str(path.relative_to(REPO)), path.read_text("utf-8"))]
    assert not offences, "point to docs/paper-notes.md instead:\n" + "\n".join(offences)


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_no_reference_outside_the_project_in_help(script):
    proc = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                          text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert "usage" in proc.stdout.lower()
    text = proc.stdout + proc.stderr
    offences = (_offences(f"{script.name} --help", text)
                + _offences(f"{script.name} --help", text, NOTEBOOK))
    assert not offences, "\n".join(offences)


_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page):
    text = page.read_text("utf-8")
    for target in _LINK.findall(text):
        if re.match(r"[a-z]+:", target):  # http(s): a web page, not a file of the project
            continue
        assert (page.parent / target).exists(), f"{page.name}: broken link {target}"


def test_the_paper_notes_cover_the_project_choices():
    notes = (REPO / "docs" / "paper-notes.md").read_text("utf-8")
    for topic in ("k_d = 10 /s", "P = W", "Q = W", "damped least squares", "circle of radius",
                  "armature", "initial configuration", "eq. 13", "eq. 14", "eq. 15–16",
                  "eq. 17", "(8)"):
        assert topic in notes, topic
    readme = (REPO / "README.md").read_text("utf-8")
    assert "docs/paper-notes.md" in readme and "docs/performance.md" in readme


def test_the_readme_is_a_front_door():
    text = (REPO / "README.md").read_text("utf-8")
    assert len(text.splitlines()) <= README_MAX_LINES
    quickstart = text.split("## Quickstart", 1)[1]
    commands = re.search(r"```bash\n(.*?)```", quickstart, re.S).group(1).strip().splitlines()
    assert commands == QUICKSTART
    for page in ("paths", "robots", "limits", "ik", "performance", "paper-notes",
                 "architecture", "command-line"):
        assert f"(docs/{page}.md)" in text, page
    assert "(CHANGELOG.md)" in text


def _python_blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text("utf-8"), re.S)


@pytest.mark.parametrize("page", [p for p in sorted((REPO / "docs").glob("*.md"))
                                  if _python_blocks(p)], ids=lambda p: p.name)
def test_the_docs_python_examples_run(page):
    """Every Python block of a page runs as printed, from the checkout's top folder."""
    code = "\n".join(_python_blocks(page))
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                          text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stderr


def _package_modules() -> set[str]:
    src = REPO / "src" / "projik"
    names = set()
    for path in src.rglob("*.py"):
        parts = path.relative_to(src.parent).with_suffix("").parts
        names.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _api_pages_modules() -> set[str]:
    """The modules the API pages document: each ``automodule``, and every module of the
    subpackage named by a ``projik-modules`` directive (docs/conf.py)."""
    documented = set()
    for page in (REPO / "docs" / "api").glob("*.rst"):
        text = page.read_text("utf-8")
        documented |= set(re.findall(r"^\.\. automodule:: (\S+)$", text, re.M))
        for package in re.findall(r"^\.\. projik-modules:: (\S+)$", text, re.M):
            folder = REPO / "src" / Path(*package.split("."))
            documented |= {f"{package}.{p.stem}" for p in folder.glob("*.py")
                           if p.stem != "__init__"}
    return documented


def test_every_module_has_its_api_page():
    assert _api_pages_modules() == _package_modules()


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None
                    or importlib.util.find_spec("myst_parser") is None,
                    reason='sphinx or myst-parser is not installed (pip install ".[docs]")')
def test_the_docs_build_without_warnings(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                           "html", str(REPO / "docs"), str(tmp_path / "html")],
                          capture_output=True, text=True, timeout=600,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for page in ("index", "paths", "robots", "limits", "ik", "performance", "architecture",
                 "changelog", "api/solve", "api/model"):
        assert (tmp_path / "html" / f"{page}.html").is_file(), page
    built = "".join(p.read_text("utf-8") for p in (tmp_path / "html" / "api").glob("*.html"))
    for module in sorted(_package_modules()):
        assert f'id="module-{module}"' in built, module


def test_license_is_apache_2_and_declared():
    text = (REPO / "LICENSE").read_text("utf-8")
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text
    assert "Copyright 2026 The projik authors" in text
    assert "[yyyy]" not in text
    project = tomllib.loads((REPO / "pyproject.toml").read_text("utf-8"))["project"]
    assert project["license"] == "Apache-2.0"
    assert project["license-files"] == ["LICENSE"]

"""What users read points only inside the project: the README, docs/*.md, the robot files,
the scripts (source and --help) and the package's modules never name a file outside the
repository (the paper's reading lives in docs/paper-notes.md) nor an issue tracker number;
the links of the README and of docs/*.md resolve; the project carries its license."""

from __future__ import annotations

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
#: Text that points outside the repository or to an issue tracker.
FORBIDDEN = {
    "NOTES.md": re.compile(r"(?<![\w-])NOTES\.md"),
    "shared/": re.compile(r"\bshared/"),
    "seed-paper.md": re.compile(r"seed-paper\.md"),
    "issue N": re.compile(r"\bissues? #?\d", re.IGNORECASE),
}


def _offences(name: str, text: str) -> list[str]:
    found = []
    for number, line in enumerate(text.splitlines(), start=1):
        for what, pattern in FORBIDDEN.items():
            if pattern.search(line):
                found.append(f"{name}:{number}: {what}: {line.strip()[:100]}")
    return found


def _files() -> list[Path]:
    files = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")),
             *sorted((REPO / "src" / "projik").glob("*.py")),
             *sorted((REPO / "robots").glob("*.toml")), *SCRIPTS]
    assert len(files) > 10
    return files


def test_the_patterns_catch_what_they_must():
    text = ("see NOTES.md\n../shared/paper\nthe targets of issue 5\nIssue 12 says\n"
            "docs/paper-notes.md is fine\na shared machine is fine\nissues are fine\n")
    assert [line.split(": ")[1] for line in _offences("x", text)] == [
        "NOTES.md", "shared/", "issue N", "issue N"]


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
    offences = _offences(f"{script.name} --help", proc.stdout + proc.stderr)
    assert not offences, "\n".join(offences)


_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("page", [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))],
                         ids=lambda p: p.name)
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


def test_license_is_apache_2_and_declared():
    text = (REPO / "LICENSE").read_text("utf-8")
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text
    assert "Copyright 2026 The projik authors" in text
    assert "[yyyy]" not in text
    project = tomllib.loads((REPO / "pyproject.toml").read_text("utf-8"))["project"]
    assert project["license"] == "Apache-2.0"
    assert project["license-files"] == ["LICENSE"]

"""The house rules of ``src/projik``, checked on the code itself (read with ``ast``, not run):

- the stages of the data flow are layers (``[tool.importlinter]`` in ``pyproject.toml``):
  ``cli`` > ``report`` > ``solve`` > ``paths`` > ``model`` > ``_fast``, ``errors``; a module
  imports only from its own layer or the ones below;
- there is no import circle between modules;
- no module imports a private name (``_x``) of another module;
- no function or method is longer than :data:`MAX_FUNCTION_LINES` lines.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import projik

PACKAGE = Path(projik.__file__).parent
ROOT = Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 60
LAYERS = ("cli", "report", "solve", "paths", "model", "")  # "" is the top: _fast, errors


def _modules() -> dict[str, Path]:
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        rel = f.relative_to(PACKAGE.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = f
    return out


MODULES = _modules()


def _imports(name: str, path: Path):
    """(imported module, imported names, line) of every ``import``/``from`` in a module,
    relative imports resolved."""
    is_package = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            yield module, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "projik" or len(parts) < 2 or parts[1] == "robots":
        return None
    sub = parts[1] if parts[1] in LAYERS else ""
    return LAYERS.index(sub)


def _target(module: str, name: str) -> str:
    sub = f"{module}.{name}"
    return sub if sub in MODULES else module


def test_every_stage_is_a_subpackage():
    for stage in LAYERS[:-1]:
        assert (PACKAGE / stage / "__init__.py").is_file()
    flat = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert flat == ["__init__", "_fast", "errors"]


def test_no_module_imports_from_a_higher_layer():
    wrong = []
    for name, path in MODULES.items():
        if name == "projik":
            continue  # the package's public face gathers every layer
        own = _layer(name)
        for module, names, line in _imports(name, path):
            for target in [_target(module, n) for n in names] or [module]:
                other = _layer(target)
                if other is not None and own is not None and other < own:
                    wrong.append(f"{path.name}:{line} ({name}) imports {target}")
    assert wrong == []


def test_no_import_circle():
    graph = {name: set() for name in MODULES}
    for name, path in MODULES.items():
        if path.name == "__init__.py":
            continue
        for module, names, _ in _imports(name, path):
            for target in [_target(module, n) for n in names] or [module]:
                if target in MODULES and target != name and MODULES[target].name != "__init__.py":
                    graph[name].add(target)
    # a circle exists iff a depth-first search meets a module still on its stack
    state: dict[str, int] = {}
    circles = []

    def visit(v, stack):
        state[v] = 1
        for w in graph[v]:
            if state.get(w) == 1:
                circles.append(stack[stack.index(w):] + [w])
            elif w not in state:
                visit(w, stack + [w])
        state[v] = 2

    for v in graph:
        if v not in state:
            visit(v, [v])
    assert circles == []


def test_no_private_name_crosses_modules():
    crossing = []
    for name, path in MODULES.items():
        for module, names, line in _imports(name, path):
            if not module.startswith("projik"):
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__") and f"{module}.{n}" not in MODULES:
                    crossing.append(f"{path.relative_to(PACKAGE)}:{line} imports {module}.{n}")
    assert crossing == []


def test_no_function_is_longer_than_sixty_lines():
    long = []
    for path in MODULES.values():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} "
                                f"({lines} lines)")
    assert long == []


@pytest.mark.skipif(shutil.which("lint-imports") is None and
                    not (Path(sys.executable).parent / "lint-imports").exists(),
                    reason="import-linter is not installed (pip install '.[dev]')")
def test_import_linter_keeps_the_layer_contract():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    proc = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 broken" in proc.stdout

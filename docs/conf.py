"""Sphinx configuration of projik's manual: the pages of docs/ (Markdown, through
myst-parser) and the API reference generated from the docstrings (autodoc, napoleon for
their Google style).

Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html`` (``pip install
".[docs]"`` first).
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive
from docutils.statemachine import StringList
from sphinx.util.nodes import nested_parse_with_titles

HERE = Path(__file__).resolve().parent
# A checkout without an install still documents its own source.
try:
    import projik
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(HERE.parent / "src"))
    import projik

os.environ.setdefault("MPLBACKEND", "Agg")

project = "projik"
author = "The projik authors"
copyright = "2026, The projik authors"
release = projik.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]

# Markdown: ``$...$`` maths, and headings as link targets (``page.md#a-heading``).
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# Docstrings: Google style ("Args:", "Returns:", "Raises:", "Attributes:").
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_attr_annotations = True

autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "member-order": "bysource",
}
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
autodoc_class_signature = "mixed"

html_theme = "alabaster"
html_title = f"projik {release}"
html_static_path: list[str] = []


#: The modules of each subpackage in the order of the data flow; a module not listed here
#: (a new one) follows them in alphabetical order.
MODULE_ORDER = {
    "projik.cli": ["run_trajectory", "solve_ik", "reachability", "parsing", "preflight"],
    "projik.report": ["limits", "results", "plots", "viewer"],
    "projik.solve": ["laws", "correctors", "objectives", "step", "tracking", "ik", "batch"],
    "projik.paths": ["targets", "trajectories", "waypoints", "retiming"],
    "projik.model": ["description", "urdf", "robot", "loading", "limits"],
}


def package_modules(package: str) -> list[str]:
    """The modules of a subpackage of projik (``projik.solve`` ...), in the order of
    :data:`MODULE_ORDER`, new ones last."""
    found = [m.name for m in pkgutil.iter_modules(importlib.import_module(package).__path__)
             if not m.ispkg]
    order = MODULE_ORDER.get(package, [])
    known = [m for m in order if m in found]
    return [f"{package}.{m}" for m in known + sorted(set(found) - set(order))]


class ModulesDirective(Directive):
    """``.. projik-modules:: projik.solve``: one section and one ``automodule`` for every
    module of the subpackage, so that a new module gets its API page without an edit."""

    required_arguments = 1

    def run(self):
        """The sections, parsed as if they were written in the page."""
        lines = StringList()
        for name in package_modules(self.arguments[0]):
            for line in (name, "-" * len(name), "", f".. automodule:: {name}", ""):
                lines.append(line, "<projik-modules>")
        node = nodes.section()
        node.document = self.state.document
        nested_parse_with_titles(self.state, lines, node)
        return node.children


def _skip_field_properties(app, what, name, obj, skip, options):
    """Skip the fields of a record that its class docstring already describes under
    "Attributes:": the properties whose docstring says "See the class." (``StepResult``)
    and the fields of a named tuple ("Alias for field number N")."""
    doc = getattr(obj, "__doc__", None) or ""
    if isinstance(obj, property) and doc == "See the class.":
        return True
    if what == "class" and doc.startswith("Alias for field number"):
        return True
    return None


def setup(app):
    """Sphinx hook: register :func:`_skip_field_properties` and :class:`ModulesDirective`."""
    app.connect("autodoc-skip-member", _skip_field_properties)
    app.add_directive("projik-modules", ModulesDirective)

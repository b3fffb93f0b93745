"""Sphinx configuration of optarm's documentation (API reference from the docstrings).

Build: ``pip install -e ".[docs]" && sphinx-build -W --keep-going -b html docs docs/_build``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from sphinx.util import inspect as sphinx_inspect

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import optarm  # noqa: E402

# Sphinx renders an alias nested in another hint (``ArrayLike | None``, ``tuple[ArrayLike, ...]``)
# by the repr of its placeholder, "TypeAliasForwardRef('...')" (sphinx-doc/sphinx#9736, open):
# give that placeholder the alias's name as its repr.
if hasattr(sphinx_inspect, "TypeAliasForwardRef"):
    sphinx_inspect.TypeAliasForwardRef.__repr__ = lambda self: self.name

project = "optarm"
author = "the optarm developers"
copyright = "2026, the optarm developers"
release = version = optarm.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "README.md"]
templates_path = ["_templates"]

autosummary_generate = True
autosummary_ignore_module_all = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# Show numpy's ArrayLike by name, not as its expanded union (_SupportsArray, _NestedSequence,
# ...); the modules use ``from __future__ import annotations``, so their hints are the names.
autodoc_type_aliases = {"ArrayLike": "~numpy.typing.ArrayLike"}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
default_role = "py:obj"
nitpicky = False
myst_heading_anchors = 3

html_theme = "alabaster"
html_title = f"optarm {release}"
html_static_path: list[str] = []

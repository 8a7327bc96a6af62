"""Sphinx configuration of the API reference and the guides.

Build (the README's command; CI runs it with warnings as errors)::

    .venv/bin/sphinx-build -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

from granular_crack import __version__

project = "granular-crack"
author = "The granular-crack developers"
copyright = "2026, the granular-crack developers"
release = version = __version__

extensions = [
    "myst_parser",  # the guides stay Markdown
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",  # numpydoc sections in docstrings
    "sphinx.ext.viewcode",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# Generated tables (benchmarks/*.py write them) are read where a guide names them, not as pages.
exclude_patterns = ["_build", "examples", "*.ipynb", ".ipynb_checkpoints", "*.table.md"]

# The guides link to files beside them (scene files, figures), which are not documents.
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

autodoc_default_options = {
    "members": True,  # a module's __all__ decides what is public
    "undoc-members": False,
    "show-inheritance": True,
}
autodoc_member_order = "bysource"
# In the signature: a hint such as NDArray[np.bool_] in a description would be read as RST (bool_ a link).
autodoc_typehints = "signature"
autodoc_class_signature = "separated"
# The package's docstrings are numpydoc (ruff's pydocstyle and tests/test_docstyle.py keep them so);
# with Google sections off, a stray "Args:" would show as text rather than pass for a parameter list.
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
# Types as numpydoc writes them ("ndarray of float64, shape (T,)"): each name a class reference of
# its own. Left as plain text, Sphinx would cross-reference every word of a type by suffix (the
# "n" of "shape (n,)" would match every attribute named n).
napoleon_preprocess_types = True
# Annotations such as NDArray[np.bool_] would be read as RST (bool_ a link): the docstrings give the types.
napoleon_attr_annotations = False
# Attributes sections as fields of the class: autodoc documents the attrs fields themselves too.
napoleon_use_ivar = True

html_theme = "alabaster"
html_title = f"granular-crack {version}"

"""Sphinx configuration of the taichi_shear documentation (MyST Markdown, furo).

Build: ``sphinx-build -W --keep-going -n docs docs/_build/html``. The scenario reference is
written from the schema at build time (``_ext/schema_reference.py``), the command line from the
parser (sphinx-argparse) and the API from the docstrings (autodoc, napoleon), so none of them
can drift from the code.
"""
from __future__ import annotations

import os
import sys
from importlib.metadata import version as _version
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
# Taichi would ask its version server at import; the docs build runs without network.
os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

project = "taichi_shear"
author = "the taichi_shear authors"
copyright = "the taichi_shear authors"
release = _version("taichi_shear")
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinxarg.ext",
    "schema_reference",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]

# Options are written as typed: "--out" stays two hyphens, not an en dash.
smartquotes = False

myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

napoleon_google_docstring = True
napoleon_numpy_docstring = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_default_options = {"members": True}


nitpicky = True


napoleon_custom_sections = [(name, "params_style") for name in
                            ("Physics", "Lattice", "Layers", "Fluctuations", "Sampling",
                             "Numerics")]

# Names the docstrings use that the documentation does not document itself: NumPy's and the
# standard library's classes (no intersphinx: the build runs offline) and the exceptions
# raised from inside the packages.
nitpick_ignore = [("py:class", "numpy.ndarray"), ("py:class", "pathlib.Path"),
                  ("py:exc", "RunDirError"), ("py:exc", "FitError"),
                  ("py:exc", "NPZ_DAMAGE"), ("py:exc", "InputError"),
                  ("py:exc", "ConstantsError")]

html_theme = "furo"
html_title = f"taichi_shear {release}"
html_static_path = ["_static"]
html_css_files = ["reference.css"]

"""Sphinx configuration of the fenics-triad docs (MyST markdown, API from docstrings).

    sphinx-build -W -b html docs docs/_build/html

The result and cost tables are generated from docs/results before the build.
"""

import sys
from pathlib import Path

here = Path(__file__).resolve().parent
sys.path.insert(0, str(here))
sys.path.insert(0, str(here.parent))

import make_tables  # noqa: E402

make_tables.main()

project = "fenics-triad"
author = "the fenics-triad developers"
copyright = "the fenics-triad developers, MIT licence"
extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "results", "_generated"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
autodoc_member_order = "bysource"
autodoc_typehints = "none"
html_theme = "alabaster"
html_static_path = []

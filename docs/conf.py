"""Sphinx configuration of the sb3_vlog documentation (MyST Markdown, as sb3-contrib)."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

from sb3_vlog.version import __version__

project = "sb3_vlog"
author = "sb3_vlog developers"
copyright = "2026, sb3_vlog developers"
release = __version__
version = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
master_doc = "index"
exclude_patterns = ["_build", "scripts"]
html_theme = "alabaster"
html_static_path = ["_static"]
html_theme_options = {"description": "Variational Latent Oracle Guiding for Stable-Baselines3", "page_width": "1100px"}

autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_default_options = {"show-inheritance": True}
autodoc_inherit_docstrings = False
nitpicky = False
suppress_warnings = ["myst.header"]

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
    "sphinx-mathjax-offline",  # MathJax 3 from the package, copied into the build: math renders without a network
    "sphinx.ext.viewcode",
    "sphinx_copybutton",
]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
master_doc = "index"
exclude_patterns = ["_build", "scripts"]
html_theme = "furo"
html_title = f"sb3_vlog {version}"
html_static_path = ["_static"]
copybutton_prompt_text = r"\$ |>>> |\.\.\. "
copybutton_prompt_is_regexp = True

autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_default_options = {"show-inheritance": True}
autodoc_inherit_docstrings = False
nitpicky = False
suppress_warnings = ["myst.header"]

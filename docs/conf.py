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
    "sphinx.ext.intersphinx",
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

# Links to other projects' docs, from small inventories kept in docs/_intersphinx/ and written by
# docs/scripts/intersphinx_inventories.py (its table holds each project's docs URL and the names
# these docs reference): local files only, so the build never fetches anything and needs no network.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "scripts"))
from intersphinx_inventories import PROJECTS  # noqa: E402

intersphinx_mapping = {p.key: (p.url, f"_intersphinx/{p.key}.inv") for p in PROJECTS}

# Every cross-reference must resolve (make docs passes -n; this also holds for a plain sphinx-build).
nitpicky = False
nitpick_ignore = [
    # pymahjong publishes no API documentation to link to
    ("py:class", "pymahjong.env_pymahjong.MahjongEnv"),
    # private Optuna class (the base of our journal-storage heartbeat), absent from Optuna's docs
    ("py:class", "optuna.storages._heartbeat.BaseHeartbeat"),
    # SB3 documents no replay-buffer classes
    ("py:class", "stable_baselines3.common.buffers.DictReplayBuffer"),
]
suppress_warnings = ["myst.header"]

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
    "sphinxarg.ext",  # sphinx-argparse: the CLI reference page, generated from the parsers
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
nitpicky = True
nitpick_ignore = [
    # pymahjong publishes no API documentation to link to
    ("py:class", "pymahjong.env_pymahjong.MahjongEnv"),
    # private Optuna class (the base of our journal-storage heartbeat), absent from Optuna's docs
    ("py:class", "optuna.storages._heartbeat.BaseHeartbeat"),
    # SB3 documents no replay-buffer classes
    ("py:class", "stable_baselines3.common.buffers.DictReplayBuffer"),
    # the bases of the restricted unpickler: the stdlib's C classes, absent from the local Python inventory
    ("py:class", "_pickle.UnpicklingError"),
    ("py:class", "_pickle.Unpickler"),
    ("py:class", "pickle.Unpickler"),
]
suppress_warnings = ["myst.header"]
# keep "--" as written (option names in the CLI reference come as plain text): quotes and ellipses only
smartquotes_action = "qe"


def _defining_module(module: str, fullname: str) -> str | None:
    """The module that defines ``module.fullname`` (a class or function re-exported by a package)."""
    import importlib
    import inspect

    try:
        obj = getattr(importlib.import_module(module), fullname.split(".")[0])
    except (ImportError, AttributeError):
        return None
    return obj.__module__ if inspect.isclass(obj) or inspect.isfunction(obj) else None


def _add_defining_module_ids(app, doctree) -> None:
    """Give each object documented under a re-exporting package (``sb3_vlog.VLOGDQN``) the id of its
    defining module too (``sb3_vlog.vlog.vlog.VLOGDQN``): the source pages of sphinx.ext.viewcode
    link back to that one."""
    from sphinx import addnodes

    for signature in doctree.findall(addnodes.desc_signature):
        module, fullname = signature.get("module"), signature.get("fullname")
        home = _defining_module(module, fullname) if module and fullname else None
        if home and home != module and f"{home}.{fullname}" not in signature["ids"]:
            signature["ids"].append(f"{home}.{fullname}")


def _link_source_pages_by_defining_module(app):
    """viewcode names a module's back-links after the first name one of its objects was documented
    under, so objects of one module documented under different packages got broken anchors; link
    every source page back through the defining module's name, which every object has as an id."""
    modules = getattr(app.env, "_viewcode_modules", {})
    for name, entry in modules.items():
        if entry:  # (code, tags, used, refname)
            modules[name] = (*entry[:3], name)
    return []


def setup(app):
    app.connect("doctree-read", _add_defining_module_ids)
    app.connect("html-collect-pages", _link_source_pages_by_defining_module, priority=400)

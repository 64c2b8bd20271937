"""Sphinx configuration of the evorl-deap documentation (``sphinx-build -W docs out``)."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.abspath(".."))
sys.path.insert(0, os.path.abspath("."))
os.environ.setdefault("MPLBACKEND", "Agg")

from inventories import intersphinx_mapping as _fallback_mapping  # noqa: E402

import evorl_deap  # noqa: E402

project = "evorl-deap"
author = "evorl-deap developers"
copyright = "2026, evorl-deap developers"
release = evorl_deap.__version__
version = release

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.viewcode",
              "sphinx.ext.intersphinx"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}
napoleon_google_docstring = False
napoleon_numpy_docstring = False
exclude_patterns = ["_build"]

# Links to DEAP, gymnasium, numpy and torch: each project's own inventory when the network is
# there, else the fallback entries of inventories.py (so an offline build passes with -W).
intersphinx_mapping = _fallback_mapping(
    Path(tempfile.gettempdir()) / f"evorl-deap-docs-inventories-{os.getuid()}"
)
intersphinx_timeout = 10

# Furo scrolls a long code line sideways instead of cutting it off.
html_theme = "furo"
html_static_path: list[str] = []
nitpicky = False

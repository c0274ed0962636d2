"""Sphinx configuration of the gmpc documentation.

Build with ``make docs``
(``sphinx-build -j auto -W --keep-going -q -b html docs docs/_build/html``).
Generated sources land in ``docs/auto_examples`` (sphinx-gallery) and ``docs/api/_generated``
(autosummary); both are build artefacts.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # headless MuJoCo rendering in the tutorials

import gmpc  # noqa: E402  (installed in the venv; no sys.path edits)
from gmpc import columns  # noqa: E402

rst_epilog = f".. |schema_version| replace:: {columns.SCHEMA_VERSION}\n"

# -- project ---------------------------------------------------------------------------
project = "gmpc"
author = "gmpc developers"
copyright = "gmpc developers"  # noqa: A001
release = gmpc.__version__
version = ".".join(release.split(".")[:2])

# -- extensions ------------------------------------------------------------------------
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 shipped on PyPI, copied into _static: no CDN
    "sphinx.ext.doctest",
    "sphinx.ext.viewcode",
    "sphinx_gallery.gen_gallery",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = [
    "_build",
    "_includes",  # Markdown fragments included by other pages, not pages themselves
    "**/GALLERY_HEADER.rst",
    "auto_examples/**/*.ipynb",
    "auto_examples/**/*.py",
    "auto_examples/**/*.zip",
    "auto_examples/**/*.json",
    "auto_examples/**/*.md5",
]
nitpicky = False
# Objects (functions, classes) are not entries of the table of contents: the theme
# resolves the whole toctree for every page, and the API pages' thousands of object
# entries made that most of a build's time. The API pages still document every object;
# only their side table of contents no longer lists them.
toc_object_entries = False

# -- autodoc / autosummary / napoleon ---------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "member-order": "bysource",
}
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
autodoc_class_signature = "separated"
autodoc_preserve_defaults = False
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_attr_annotations = True

# A package re-exports its submodules' public objects in ``__all__``; its page documents
# only what the package itself defines (``:ignore-module-all:`` in
# ``_templates/autosummary/module.rst``), so each object is described once, on the page of
# the module that defines it. Objects defined in a private module (``gmpc.lie._se2_type``,
# ``gmpc.plants._base``) are documented where they are re-exported: their ``__module__``
# is pointed at the public package for the docs build only.
API_PACKAGES = ("gmpc", "problems", "dm_tasks", "analysis")


def _public_home(package_names: tuple[str, ...]) -> None:
    import importlib
    import inspect
    import pkgutil

    for top in package_names:
        root = importlib.import_module(top)
        mods = [root] + [
            importlib.import_module(m.name)
            for m in pkgutil.walk_packages(root.__path__, prefix=top + ".")
            if m.ispkg and not any(part.startswith("_") for part in m.name.split("."))
        ]
        for mod in mods:
            for name in getattr(mod, "__all__", ()):
                obj = getattr(mod, name, None)
                home = getattr(obj, "__module__", "") or ""
                private = any(part.startswith("_") for part in home.split("."))
                if (inspect.isclass(obj) or inspect.isfunction(obj)) and private and \
                        home.startswith(mod.__name__ + "."):
                    obj.__module__ = mod.__name__


_public_home(API_PACKAGES)

# -- math --------------------------------------------------------------------------------
# Equations are numbered per theory page ("(3.2)": page 3 of the numbered theory toctree),
# so references across pages are unambiguous.
numfig = True
numfig_secnum_depth = 1
math_numfig = True
math_number_all = False
math_eqref_format = "({number})"
# Math renders offline (an air-gapped PC, a CI artefact): MathJax is loaded from the built
# site's own _static/mathjax (copied there by sphinx-mathjax-offline), never from a CDN.
mathjax_path = "mathjax/tex-chtml.js"
mathjax3_config = {
    "tex": {
        "macros": {
            "se": r"\mathfrak{se}(2)",
            "SE": r"\mathrm{SE}(2)",
            "Exp": r"\operatorname{Exp}",
            "Log": r"\operatorname{Log}",
            "Ad": r"\operatorname{Ad}",
            "ad": r"\operatorname{ad}",
            "adm": r"\operatorname{adm}",
        }
    }
}

# -- doctest -----------------------------------------------------------------------------
# ``sphinx-build -b doctest docs docs/_build/doctest`` runs the theory pages' examples and
# the ``>>>`` examples of the API docstrings (tests/test_docs_doctest.py runs the same
# without Sphinx); docstring examples assume their module's namespace.
doctest_global_setup = """
import numpy as np
from gmpc.lie import SE2
from gmpc.spec import Spec
"""

# -- sphinx-gallery --------------------------------------------------------------------
# Executed pages are reused when neither the example nor the code it runs changed (the key
# covers both; docs/_gallery_cache.py): a fresh clone of unchanged code executes nothing,
# and a page made by other code is executed again, never shown stale.
import importlib.util  # noqa: E402

_spec = importlib.util.spec_from_file_location(
    "_gallery_cache", Path(__file__).with_name("_gallery_cache.py"))
assert _spec is not None and _spec.loader is not None
_gallery_cache = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_gallery_cache)

_GALLERY = _gallery_cache.restore(Path(__file__).parent / "examples",
                                  Path(__file__).parent / "auto_examples")

sphinx_gallery_conf = {
    "examples_dirs": ["examples"],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"__init__\.py|(^|/)_",  # _results.py: a helper, not a page
    "subsection_order": ["examples/tutorials", "examples/paper", "*"],
    "within_subsection_order": "FileNameSortKey",
    "nested_sections": True,
    "download_all_examples": False,
    "write_computation_times": False,
    "show_memory": False,
    "min_reported_time": 1,
    "abort_on_example_error": False,
    "only_warn_on_example_error": False,
    "remove_config_comments": True,
    "capture_repr": ("_repr_html_", "__repr__"),
    "matplotlib_animations": False,
    # examples run in as many processes as sphinx-build's -j (``make docs``: -j auto)
    "parallel": True,
}

# -- html --------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"gmpc {release}"
html_show_sourcelink = False

# -- the benchmark table (reproducing.rst) ------------------------------------------------
# ``.. benchmark-results:: ../benchmarks/results.md`` renders that Markdown file (written by
# ``python benchmarks/run.py``) if it exists, and a note saying how to produce it otherwise,
# so a fresh clone builds without it.
from docutils import nodes  # noqa: E402
from sphinx.util.docutils import SphinxDirective  # noqa: E402


class BenchmarkResults(SphinxDirective):
    """Include a Markdown results file when it exists (myst parser), else a note."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:  # noqa: D102
        _, path = self.env.relfn2path(self.arguments[0])
        self.env.note_dependency(path)
        if Path(path).is_file():
            self.state_machine.insert_input(
                [f".. include:: {self.arguments[0]}", "   :parser: myst_parser.sphinx_", ""],
                self.state_machine.document.current_source or "",
            )
            return []
        note = nodes.note()
        note += nodes.paragraph(
            text="No benchmark results in this build: run `python benchmarks/run.py` "
            "(or `gmpc bench`), which writes benchmarks/results.md, then rebuild the docs."
        )
        return [note]


class ColumnSchema(SphinxDirective):
    """``.. column-schema:: STEP`` renders a table of :mod:`gmpc.columns` (one source)."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:  # noqa: D102
        table = getattr(columns, self.arguments[0])
        self.state_machine.insert_input(columns.schema_table(table).splitlines(),
                                        self.state_machine.document.current_source or "")
        return []


def _drop_object_base(app, name, obj, options, bases):  # noqa: ANN001
    """``show-inheritance`` without the uninformative ``Bases: object``."""
    if object in bases:
        bases.remove(object)


def setup(app):  # noqa: D103
    # sphinx-mathjax-offline only copies MathJax into _static when the build has finished;
    # it does not declare that it is safe for parallel builds, which makes `-j` read
    # serially (and warn, an error under -W)
    mathjax = app.extensions["sphinx-mathjax-offline"]
    mathjax.parallel_read_safe = mathjax.parallel_write_safe = True
    app.add_directive("benchmark-results", BenchmarkResults)
    app.add_directive("column-schema", ColumnSchema)
    app.connect("autodoc-process-bases", _drop_object_base)
    # after sphinx-gallery's own build-finished (500), which raises on a failed example:
    # only a build without errors stores its pages
    app.connect("build-finished", _store_gallery, priority=900)
    return {"parallel_read_safe": True}


def _store_gallery(app, exception):  # noqa: ANN001
    if exception is None:
        docs = Path(app.confdir)
        _gallery_cache.store(docs / "examples", docs / "auto_examples")



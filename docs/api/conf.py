"""Sphinx configuration of the teamstack API reference (docs/api).

The pages document the public API of ``teamstack/__init__.py`` from the
docstrings, those of the compiled module (``teamstack._core``, bound with
nanobind) included. They import the teamstack of the environment: the
installed package, or the checkout with the extension built in place::

    PYTHONPATH=src python3 -m sphinx -E -W --keep-going -b html docs/api build/docs

(scripts/test.sh runs it, warnings as errors).
"""

import inspect
import re

import teamstack

project = "teamstack"
version = release = teamstack.__version__
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
# The constructor's signature of a class bound with nanobind is the first line of
# its __init__ docstring: "both" makes autodoc read it there.
autoclass_content = "both"
autodoc_inherit_docstrings = False  # a Python subclass (Custom) keeps its own constructor signature
autodoc_typehints = "signature"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
nitpicky = False
html_theme = "alabaster"
exclude_patterns = ["_build"]


_NB_PROPERTY = re.compile(r"^\(self\)\s*->\s*(.+)$")


def _property_type(app, what, name, obj, options, lines):
    """Give a property's description its type, so that napoleon reads "type: text".

    nanobind starts a property's docstring with the getter's signature
    ``(self) -> T`` (which autodoc drops); a Python property has its getter's
    return annotation. Without this, napoleon would take the words before a
    colon of the description for the type.
    """
    if what != "property" or not lines:
        return
    fget = getattr(obj, "fget", None)
    first = ((getattr(fget, "__doc__", None) or "").strip().splitlines() or [""])[0]
    m = _NB_PROPERTY.match(first.strip())
    if m:
        kind = m.group(1)
    else:
        try:
            ret = inspect.signature(fget).return_annotation
        except (TypeError, ValueError):
            return
        if ret is inspect.Signature.empty:
            return
        kind = ret if isinstance(ret, str) else getattr(ret, "__name__", str(ret))
    lines[0] = f"``{kind}``: {lines[0]}"


def _drop_self(app, what, name, obj, options, signature, return_annotation):
    """A nanobind constructor's signature names ``self`` first; a class's signature does not."""
    if what == "class" and signature and signature.startswith("(self"):
        signature = "(" + signature[len("(self"):].lstrip(", ")
    return signature, return_annotation


def setup(app):
    app.connect("autodoc-process-docstring", _property_type, priority=400)  # before napoleon (500)
    app.connect("autodoc-process-signature", _drop_self)

"""The documents cite what exists: every ``docs/design.md#anchor`` cited in the
repository is an anchor of docs/design.md, and no citation of a design file or
section numbering that does not exist is left."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import teamstack as ts

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("src", "cpp", "bindings", "tests", "bench", "docs", "examples", "scripts", "fuzz", "README.md")


def _files():
    for top in SOURCES:
        p = ROOT / top
        for f in ([p] if p.is_file() else p.rglob("*")):
            if f.is_file() and f.suffix in {".py", ".hpp", ".cpp", ".md", ".yaml", ".txt", ".sh"}:
                yield f


def test_design_anchors_cited_exist():
    anchors = set(re.findall(r'<a id="([a-z0-9-]+)"></a>', (ROOT / "docs" / "design.md").read_text()))
    assert {"tasks", "levels", "hierarchy", "gains", "transitions", "switching", "structure",
            "robot-models", "errors"} <= anchors
    cited: dict[str, Any] = {}
    for f in _files():
        if f.name == "test_docs.py":
            continue
        text = f.read_text(errors="replace")
        # "docs/design.md#a, #b" and "design.md#a" (links in docs/)
        for m in re.finditer(r"design\.md#([a-z0-9-]+)((?:, #[a-z0-9-]+)*)", text):
            for a in [m.group(1)] + re.findall(r"#([a-z0-9-]+)", m.group(2)):
                cited.setdefault(a, []).append(str(f.relative_to(ROOT)))
        assert "DESIGN.md" not in text and "DESIGN §" not in text, f
    assert len(cited) >= 6
    missing = {a: files for a, files in cited.items() if a not in anchors}
    assert not missing, missing


def _anchors(doc: Path) -> set:
    """The explicit anchors of a document and the ones its headings get (GitHub's rule:
    lower case, punctuation dropped, spaces to hyphens)."""
    text = doc.read_text()
    out = set(re.findall(r'<a id="([A-Za-z0-9_-]+)"></a>', text))
    for heading in re.findall(r"^#+ +(.+?) *$", text, re.M):
        out.add(re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-"))
    return out


def test_every_cited_document_anchor_exists():
    """``docs/<file>.md#anchor`` cited anywhere (code, scripts, documents) names an anchor
    of that document: a section renamed or removed shows up here."""
    cited: dict[tuple[str, str], set[str]] = {}
    for f in _files():
        if f.name == "test_docs.py":
            continue
        for doc, anchor in re.findall(r"(?<![\w.-])([a-z_]+)\.md#([A-Za-z0-9_-]+)", f.read_text(errors="replace")):
            cited.setdefault((doc, anchor), set()).add(str(f.relative_to(ROOT)))
    assert any(doc != "design" for doc, _ in cited)
    anchors: dict[str, set[str]] = {}
    missing = {}
    for (doc, anchor), files in cited.items():
        path = ROOT / "docs" / f"{doc}.md"
        path = path if path.exists() else ROOT / f"{doc}.md"
        assert path.exists(), (doc, files)
        if anchor not in anchors.setdefault(doc, _anchors(path)):
            missing[f"{doc}.md#{anchor}"] = sorted(files)
    assert not missing, missing


def test_every_exception_class_lives_in_errors_and_is_exported():
    import teamstack.errors as E
    for name in E.__all__:
        cls = getattr(E, name)
        assert cls.__module__ == "teamstack.errors"
        assert getattr(ts, name) is cls
    assert issubclass(E.ResultNotFoundError, E.TeamstackError)
    assert issubclass(E.ScenarioWarning, UserWarning)
    # no public exception or warning class defined anywhere else in the package
    for f in (ROOT / "src" / "teamstack").rglob("*.py"):
        if f.name == "errors.py":
            continue
        public_error = r"^class [A-Za-z]\w*\((?:\w+Error|\w+Warning|Exception|UserWarning)"
        assert not re.search(public_error, f.read_text(), re.M), f


def _public_objects():
    """{dotted name: object} of the public API: ``teamstack.__all__`` and the
    ``__all__`` of the public modules it lists (tasks, gains, errors)."""
    import inspect

    out = {}
    for mod in (ts, ts.tasks, ts.gains, ts.errors):
        for name in mod.__all__:
            obj = getattr(mod, name)
            if not inspect.ismodule(obj):
                out[f"{mod.__name__}.{name}"] = obj
    return out


def _doc_text(obj) -> str:
    """A docstring without the signature lines nanobind puts first."""
    doc = (getattr(obj, "__doc__", None) or "").strip()
    if type(obj).__name__ in ("nb_func", "nb_method", "property"):
        doc = "\n".join(ln for ln in doc.splitlines() if not re.match(r"^\w*\(.*\)( -> .*)?$", ln.strip()))
    return doc.strip()


def test_api_reference_lists_the_public_api():
    """Every public name has an autodoc entry in docs/api (so the reference cannot drift)."""
    pages = "\n".join(p.read_text() for p in (ROOT / "docs" / "api").glob("*.rst"))
    current: dict[str, Any] = {}
    for m in re.finditer(r"^\.\. (currentmodule|auto\w+):: (\S+)", pages, re.M):
        if m.group(1) == "currentmodule":
            current["mod"] = m.group(2)
        elif m.group(1) != "automodule":
            current.setdefault("names", set()).add(f"{current['mod']}.{m.group(2)}")
    import importlib

    documented = set()
    for dotted in current["names"]:
        module, _, attr = dotted.rpartition(".")
        documented.add(id(getattr(importlib.import_module(module), attr)))
    # a name re-exported at the top (ts.ShapeError is ts.errors.ShapeError) is documented once
    missing = sorted(n for n, obj in _public_objects().items() if id(obj) not in documented)
    assert not missing, missing


def test_public_classes_and_functions_have_docstrings():
    """The public API, the classes bound from C++ included, documents every public member
    (constructors are described by their class's docstring)."""
    import inspect

    missing = []
    for name, obj in _public_objects().items():
        if not _doc_text(obj) and not (inspect.isclass(obj) and (obj.__doc__ or "").strip()):
            missing.append(name)
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            for member, value in vars(obj).items():
                if member.startswith("_"):
                    continue
                if not _doc_text(value):
                    missing.append(f"{name}.{member}")
    assert not missing, missing

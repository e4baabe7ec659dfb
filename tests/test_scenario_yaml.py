"""The two YAML readers of teamstack.scenario.yamltree give the same tree.

Scenario files are parsed by LibYAML's parser when PyYAML has it (the events
are then composed into nodes by the same Python composer and resolver), and by
PyYAML's pure-Python parser otherwise and for every document the fast path
refuses (so that a bad file's message is the same on every installation).
These tests compare the two readers, value by value and line by line, on every
scenario file of the repository, and check that bad documents get the pure
parser's message.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from teamstack.scenario import yamltree
from teamstack.scenario.yamltree import Invalid, Node

ROOT = Path(__file__).parent
FILES = sorted([*ROOT.joinpath("data").rglob("*.yaml"),
                *(ROOT.parent / "src" / "teamstack" / "scenario" / "bundled").glob("*.yaml"),
                *(ROOT.parent / "src" / "teamstack" / "sweep" / "bundled").glob("*.yaml")])

needs_libyaml = pytest.mark.skipif(yamltree._FastLoader is None,
                                   reason="PyYAML is built without LibYAML: there is one reader only")


def _pure(text: str) -> Node | None:
    """The tree as the pure-Python parser composes it."""
    ynode = yaml.compose(text, Loader=yamltree.Loader)
    return None if ynode is None else yamltree._Builder().build(ynode, "")


def _fast(text: str) -> Node | None:
    assert yamltree._FastLoader is not None
    ynode = yaml.compose(text, Loader=yamltree._FastLoader)
    return None if ynode is None else yamltree._Builder().build(ynode, "")


def _shape(node: Node | None) -> Any:
    """Everything a tree holds: kind, value (with its Python type), line, dotted key, key lines."""
    if node is None:
        return None
    if node.kind == "map":
        value: Any = {k: _shape(v) for k, v in node.value.items()}
    elif node.kind == "seq":
        value = [_shape(v) for v in node.value]
    else:
        value = (type(node.value).__name__, repr(node.value))
    return (node.kind, value, node.line, node.key, dict(node.key_lines))


def _outcome(read: Any, text: str) -> Any:
    try:
        return _shape(read(text))
    except (yaml.YAMLError, Invalid) as exc:
        return ("refused", type(exc).__name__)


def test_the_corpus_is_there() -> None:
    assert len(FILES) > 20 and any(p.parent.name == "broken" for p in FILES)


@needs_libyaml
@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_libyaml_and_python_readers_agree(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    pure = _outcome(_pure, text)
    assert _outcome(_fast, text) == pure
    if pure[0] != "refused":
        assert _shape(yamltree.compose(text)) == pure


@needs_libyaml
def test_the_readers_agree_on_floats_lines_anchors_and_merges() -> None:
    """The YAML 1.2 floats of yamltree.Loader (1e-3 is a number), anchors, merge keys and flow style."""
    text = ("a: 1e-3\nb: [1.0e3, .5, -2, 0x1f, .inf]\nc: &base {x: 1, y: 'two'}\n"
            "d:\n  <<: *base\n  y: 3\n\ne:\n  - null\n  - true\n  - 2026-12-15\n")
    tree = yamltree.compose(text)
    assert _shape(tree) == _shape(_pure(text))
    assert tree is not None and tree.value["a"].value == 1e-3 and tree.value["b"].value[0].value == 1000.0
    assert tree.value["d"].value["x"].value == 1 and tree.value["d"].value["y"].value == 3
    assert tree.value["e"].value[0].line == 9 and tree.value["d"].key_lines["y"] == 6


@pytest.mark.parametrize("text", [
    "a: [1, 2\n",                       # unclosed flow sequence
    "a: 1\n b: 2\n",                    # bad indentation
    "a: 'x\x07y'\n",                    # a control character
    "a: *nowhere\n",                    # undefined alias
    "a: !!python/object:os.system x\n",  # a tag that constructs objects
    "a: 1\na: 2\n",                     # duplicate key
    "[" * 100 + "]" * 100 + "\n",       # nested too deeply
])
def test_a_bad_document_gets_the_python_parsers_message(text: str) -> None:
    with pytest.raises(Invalid) as fast:
        yamltree.compose(text)
    try:
        _pure(text)
    except Invalid as exc:
        expected = (exc.message, exc.line, exc.key)
    except yaml.YAMLError:
        expected = None  # compose() turns it into an Invalid with the same parser's message: checked below
    else:  # pragma: no cover - the case must be refused
        pytest.fail("the pure parser accepted a bad document")
    if expected is not None:
        assert (fast.value.message, fast.value.line, fast.value.key) == expected
    else:
        assert fast.value.message.startswith("invalid YAML")
        saved = yamltree._FastLoader
        try:
            yamltree._FastLoader = None  # the pure path alone
            with pytest.raises(Invalid) as pure:
                yamltree.compose(text)
        finally:
            yamltree._FastLoader = saved
        assert (fast.value.message, fast.value.line, fast.value.key) == (pure.value.message, pure.value.line,
                                                                        pure.value.key)

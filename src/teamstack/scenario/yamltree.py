"""Line-aware YAML: a safe loader whose values remember their line and dotted key.

Scenario files are read with :func:`compose` into a tree of :class:`Node`
(mapping, sequence or scalar, each with the 1-based line and the dotted key
``tasks[2].gain.tf`` of where it was written). Only plain YAML is accepted: no
tags that construct objects, no recursive aliases, at most :data:`MAX_NODES`
values after alias expansion (the "billion laughs" guard) and at most
:data:`MAX_DEPTH` levels of nesting; each refusal carries a line number.

:func:`to_plain` turns a tree into plain dicts and lists for the schema
(:mod:`teamstack.scenario.schema`); the loader maps the location of a schema
error in that plain data back to its node, so every error is reported at its line.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from typing import Any, Iterable, NoReturn, Optional

import yaml

__all__ = ["Loader", "Node", "Invalid", "compose", "to_plain", "fail", "did_you_mean",
           "describe", "REMOVED", "MAX_NODES", "MAX_DEPTH"]

MAX_NODES = 200_000
"""Largest number of values in a document, aliases expanded."""
MAX_DEPTH = 64
"""Deepest nesting of lists and mappings in a document."""


class Loader(yaml.SafeLoader):
    """SafeLoader whose floats also accept ``1e-3`` and ``1.0e3``.

    PyYAML follows YAML 1.1, which reads ``1e-3`` as a string; scenario files
    are full of such values, so floats are resolved the YAML 1.2 way.

    Composing counts the nesting depth and stops at :data:`MAX_DEPTH` with the
    line of the offending value (PyYAML's composer is recursive: a deeper
    document would otherwise end in a RecursionError).
    """

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102 (PyYAML hook)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise Invalid(f"the document is nested too deeply (more than {MAX_DEPTH} levels of "
                              "lists and mappings)", mark.line + 1, None)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_FLOAT_TAG = "tag:yaml.org,2002:float"
Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag != _FLOAT_TAG]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
Loader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?
            |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
            |[-+]?\.(?:inf|Inf|INF)
            |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)

_FastLoader: Optional[type[Loader]] = None
""":class:`Loader` reading its events from LibYAML's parser (None when PyYAML is built without it): the
same events, several times faster than PyYAML's Python parser; the nodes are composed (depth guard,
lines) and resolved (floats) by :class:`Loader`'s own Python composer and resolver."""

try:
    from yaml._yaml import CParser as _CParser
except ImportError:  # pragma: no cover - PyYAML without LibYAML
    pass
else:
    class _LibYAMLLoader(_CParser, Loader):
        check_node = yaml.composer.Composer.check_node
        get_node = yaml.composer.Composer.get_node
        get_single_node = yaml.composer.Composer.get_single_node

        def __init__(self, stream: str) -> None:
            _CParser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)

    _FastLoader = _LibYAMLLoader


_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MERGE_TAG = "tag:yaml.org,2002:merge"


class _Invalid(Exception):
    """Internal: a validation failure, turned into ScenarioError by the caller."""

    def __init__(self, message: str, line: int | None, key: str | None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line
        self.key = key


Invalid = _Invalid


@dataclass
class Node:
    """A YAML value with its location.

    ``kind`` is ``'map'`` (``value``: dict key -> Node, ``key_lines``: key ->
    line of the key), ``'seq'`` (``value``: list of Node) or ``'scalar'``.
    ``line`` is the line of the key this value belongs to (for a mapping
    value) or of the value itself (sequence items, the document root); None for
    a tree made from plain data (overrides).
    """

    kind: str
    value: Any
    line: Optional[int]
    key: str
    key_lines: dict[Any, Optional[int]] = field(default_factory=dict)
    removed: dict[Any, int] = field(default_factory=dict)
    """Keys a variant set to null where nothing was set (key -> line)."""

    def get(self, name: str) -> Node | None:
        """Child ``name`` of a mapping, or None."""
        return self.value.get(name) if self.kind == "map" else None

    def child_key(self, name: Any) -> str:
        """Dotted key of a (possibly missing) child.

        A present child reports its own key: after a variant is merged into
        the base (see :func:`_merge_nodes`) a mapping can hold children from
        both places, each keeping the key of where it was written.
        """
        if self.kind == "map" and name in self.value:
            return self.value[name].key
        return f"{self.key}.{name}" if self.key else str(name)


class _Builder:
    """Converts a composed PyYAML node graph to a :class:`Node` tree."""

    def __init__(self) -> None:
        self._cons = Loader("")
        self._active: set[int] = set()
        self._count = 0
        self._depth = 0
        self._top: tuple[int, str] | None = None

    def build(self, ynode: yaml.Node, key: str, line: int | None = None) -> Node:
        """Convert ``ynode``; ``line`` overrides the node's own line."""
        own_line = ynode.start_mark.line + 1
        where = own_line if line is None else line
        self._count += 1
        if self._count > MAX_NODES:
            # aliases make the node's own line meaningless here: report the top-level key being expanded
            line, top = self._top if self._top is not None else (where, key)
            _fail(line, top, f"the document is too large (more than {MAX_NODES} values, "
                  "after expanding aliases)")
        if self._depth == 1:
            self._top = (where, key)
        if self._depth >= MAX_DEPTH:
            _fail(where, key, f"the document is nested too deeply (more than {MAX_DEPTH} levels of "
                  "lists and mappings)")
        self._depth += 1
        try:
            return self._build(ynode, key, own_line, where)
        finally:
            self._depth -= 1

    def _build(self, ynode: yaml.Node, key: str, own_line: int, where: int) -> Node:
        if isinstance(ynode, yaml.ScalarNode):
            try:
                value = self._cons.construct_object(ynode)
            except yaml.MarkedYAMLError as exc:
                _fail(own_line, key, f"invalid value: {exc.problem}")
            except Exception as exc:  # PyYAML scalar constructors raise ValueError & co.
                _fail(own_line, key, f"invalid value {ynode.value!r} for tag {ynode.tag!r} ({exc})")
            return Node("scalar", value, where, key)
        if id(ynode) in self._active:
            _fail(own_line, key, "recursive alias: a value contains itself")
        self._active.add(id(ynode))
        try:
            if isinstance(ynode, yaml.SequenceNode):
                if ynode.tag != _SEQ_TAG:
                    _fail(own_line, key, f"unsupported YAML tag {ynode.tag!r} (expected a plain list)")
                items = [
                    self.build(item, f"{key}[{i}]") for i, item in enumerate(ynode.value)
                ]
                return Node("seq", items, where, key)
            assert isinstance(ynode, yaml.MappingNode)
            if ynode.tag != _MAP_TAG:
                _fail(own_line, key, f"unsupported YAML tag {ynode.tag!r} (expected a plain mapping)")
            out: dict[Any, Node] = {}
            lines: dict[Any, Optional[int]] = {}
            merged: dict[Any, tuple[Node, Optional[int]]] = {}
            for knode, vnode in ynode.value:
                kline = knode.start_mark.line + 1
                if knode.tag == _MERGE_TAG:
                    self._merge(vnode, key, merged)
                    continue
                k = self._key(knode, key)
                ckey = f"{key}.{k}" if key else str(k)
                if k in out:
                    _fail(kline, ckey, f"duplicate key {k!r} (first given on line {lines[k]})")
                lines[k] = kline
                out[k] = self.build(vnode, ckey, kline)
            for k, (child, kline) in merged.items():  # explicit keys override merged ones
                if k not in out:
                    out[k], lines[k] = child, kline
            return Node("map", out, where, key, lines)
        finally:
            self._active.discard(id(ynode))

    def _key(self, knode: yaml.Node, key: str) -> Any:
        """The Python value of a mapping key (a hashable scalar)."""
        kline = knode.start_mark.line + 1
        if not isinstance(knode, yaml.ScalarNode):
            _fail(kline, key or None, "mapping keys must be plain names, got a "
                  f"{'list' if isinstance(knode, yaml.SequenceNode) else 'mapping'}")
        try:
            k = self._cons.construct_object(knode)
            hash(k)
        except yaml.MarkedYAMLError as exc:
            _fail(kline, key or None, f"invalid key: {exc.problem}")
        except Exception as exc:  # see build()
            _fail(kline, key or None, f"invalid key {knode.value!r} ({exc})")
        return k

    def _merge(self, vnode: yaml.Node, key: str, merged: dict[Any, tuple[Node, Optional[int]]]) -> None:
        """Collect the entries of a ``<<`` merge key (earlier sources win)."""
        sources = vnode.value if isinstance(vnode, yaml.SequenceNode) else [vnode]
        for src in sources:
            if not isinstance(src, yaml.MappingNode):
                _fail(src.start_mark.line + 1, key or None,
                      "a '<<' merge key takes a mapping or a list of mappings")
            sub = self.build(src, key)
            for k, child in sub.value.items():
                merged.setdefault(k, (child, sub.key_lines[k]))


def compose(text: str) -> Node | None:
    """Parse YAML text into a :class:`Node` tree (None for an empty document)."""
    ynode = None
    if _FastLoader is not None:
        try:
            ynode = yaml.compose(text, Loader=_FastLoader)
        except (yaml.YAMLError, Invalid):
            ynode = None  # a bad document: read again below, so that its message is the Python parser's
        else:
            if ynode is None:
                return None
    try:
        if ynode is None:
            ynode = yaml.compose(text, Loader=Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = None if mark is None else mark.line + 1
        problem = exc.problem or str(exc)
        context = f" ({exc.context})" if exc.context else ""
        raise Invalid(f"invalid YAML syntax: {problem}{context}", line, None) from None
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        raise Invalid(f"invalid YAML: {exc.reason} (character {exc.character!r})", line, None) from None
    except yaml.YAMLError as exc:
        raise Invalid(f"invalid YAML: {exc}", None, None) from None
    if ynode is None:
        return None
    return _Builder().build(ynode, "")




def fail(where: Node | int | None, key: str | None, message: str) -> NoReturn:
    """Raise :class:`Invalid` at a node (or line) and key."""
    line = where.line if isinstance(where, Node) else where
    raise Invalid(message, line, key or None)


_fail = fail


def did_you_mean(word: object, choices: Iterable[Any]) -> str:
    """``"; did you mean 'x'?"`` for the closest choice, or ``""``."""
    if not isinstance(word, str):
        return ""
    pool = [c for c in choices if isinstance(c, str)]
    lowered = {c.lower(): c for c in pool}
    match = difflib.get_close_matches(word.lower(), list(lowered), n=1, cutoff=0.6)
    return f"; did you mean '{lowered[match[0]]}'?" if match else ""


def describe(v: Any) -> str:
    """Human description of a given plain value, for "got ..." messages."""
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)}"
    if v is None:
        return "nothing (null)"
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, (int, float)):
        return f"{v!r}"
    if isinstance(v, str):
        return f"string {v[:80]!r}" + ("..." if len(v) > 80 else "")
    return f"{type(v).__name__} {str(v)[:40]!r}"


class _Removed:
    """A key a variant sets to null where the base has none (see :func:`to_plain`)."""

    _instance: "_Removed | None" = None

    def __new__(cls) -> "_Removed":
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "REMOVED"


REMOVED = _Removed()
"""Plain value of a key removed by a variant that the base did not set: the schema
checks the key's name (a misspelt key is an error) and then drops it."""


def to_plain(node: Node | None) -> Any:
    """The plain Python value of a node tree (dicts, lists, scalars)."""
    if node is None:
        return None
    if node.kind == "map":
        out = {k: to_plain(v) for k, v in node.value.items()}
        for k in node.removed:
            out.setdefault(k, REMOVED)
        return out
    if node.kind == "seq":
        return [to_plain(v) for v in node.value]
    return node.value

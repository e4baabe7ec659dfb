"""Variants of a scenario (``variants:``): each variant's changes deep-merged into
the base document, then validated as a scenario of its own.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any, NoReturn, Sequence

from .build import _build_one
from .models import Variant
from .spec import BASE_RUN, Scenario
from .validate import _Warnings
from .yamltree import Invalid, Node, describe, did_you_mean, fail, to_plain

_VARIANT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}\Z")
_FILE_SUFFIXES = (".png", ".pdf", ".svg", ".eps", ".npz", ".json", ".csv", ".gif", ".mp4", ".yaml", ".yml")


def _mapping(node: Node, what: str) -> Node:
    if node.kind != "map":
        fail(node, node.key, f"expected {what} (a mapping of keys to values), got {describe(to_plain(node))}")
    return node


def _sequence(node: Node, what: str) -> list[Node]:
    if node.kind != "seq":
        fail(node, node.key, f"expected {what} (a list), got {describe(to_plain(node))}")
    return node.value


def _string(node: Node, what: str = "a non-empty string") -> str:
    v = node.value
    if node.kind != "scalar" or not isinstance(v, str) or not v.strip():
        fail(node, node.key, f"expected {what}, got {describe(to_plain(node))}")
    return v


def _description(node: Node) -> str:
    if node.kind != "scalar" or not isinstance(node.value, str):
        fail(node, node.key, f"expected a string (description), got {describe(to_plain(node))}")
    return node.value.strip()


def _check_keys(node: Node, allowed: Sequence[str], required: Sequence[str] = (), *, what: str) -> None:
    for k in node.value:
        if k in allowed:
            continue
        shown = repr(k) if isinstance(k, str) else f"{k!r} (a {type(k).__name__})"
        fail(node.key_lines[k], node.child_key(k), f"unknown key {shown} in {what}{did_you_mean(k, allowed)} "
             f"(valid keys: {', '.join(allowed)})")
    for k in required:
        if k not in node.value:
            fail(node, node.child_key(k), f"missing required key {k!r} in {what}")


def _is_null(node: Node) -> bool:
    return node.kind == "scalar" and node.value is None


def _merge_nodes(base: Node, patch: Node) -> Node | None:
    """Deep merge of a variant's ``patch`` into ``base`` (None: key removed).

    Mappings merge key by key; any other value replaces the base value (lists
    are replaced whole); ``null`` removes the key. Every value keeps the key
    and line of where it was written; a merged mapping takes the variant's.
    """
    if _is_null(patch):
        return None
    if base.kind != "map" or patch.kind != "map":
        return patch
    value, lines = dict(base.value), dict(base.key_lines)
    removed = dict(base.removed)
    for k, child in patch.value.items():
        if k not in value and _is_null(child):
            removed[k] = patch.key_lines[k]  # checked by the schema: a misspelt key is an error
            continue
        merged = _merge_nodes(value[k], child) if k in value else child
        if merged is None:
            value.pop(k, None)
            lines.pop(k, None)
        else:
            value[k] = merged
            lines[k] = patch.key_lines[k]
    return Node("map", value, patch.line, patch.key, lines, removed)


def _variant_name(node: Node, seen: dict[str, int | None]) -> str:
    name = _string(node, "a non-empty string (variant name)")
    if not _VARIANT_NAME.match(name):
        fail(node, node.key, "expected a variant name usable as a directory name (letters, digits, '_', '-' "
              f"and '.', starting with a letter or digit, at most 64 characters), got {name!r}")
    if name == BASE_RUN:
        fail(node, node.key, f"{BASE_RUN!r} is reserved: it names the scenario without changes; choose "
              "another variant name")
    if name.lower().endswith(_FILE_SUFFIXES):
        fail(node, node.key, f"variant name {name!r} looks like a file name (its results are written to a "
              "directory of that name next to the figures); choose another name")
    if name in seen:
        fail(node, node.key, f"duplicate variant name {name!r} (first defined on line {seen[name]})")
    seen[name] = node.line
    return name


def _parse_variants(node: Node, root: Node, base: Scenario, source: str | None,
                    warn: _Warnings) -> tuple[tuple[str, str, Scenario], ...]:
    """Validate ``variants`` and build each variant's scenario."""
    items = _sequence(node, "the list of variants")
    base_warnings = set(warn)
    seen: dict[str, int | None] = {}
    out = []
    for i, item in enumerate(items):
        out.append(_parse_variant(i, item, root, base, source, seen, base_warnings, warn))
    return tuple(out)


def _parse_variant(i: int, item: Node, root: Node, base: Scenario, source: str | None,
                   seen: dict[str, int | None], base_warnings: set, warn: _Warnings) -> tuple[str, str, Scenario]:
    _mapping(item, "a variant {name, description, remove_tasks, tasks, simulation, obstacles}")
    _check_keys(item, tuple(Variant.keys()), ("name",), what="a variant")
    vname = _variant_name(item.value["name"], seen)
    own = f"variants[{i}]"
    try:
        return _variant_scenario(item, vname, root, base, source, base_warnings, warn)
    except Invalid as exc:
        key = exc.key or ""
        where = "" if key == own or key.startswith((own + ".", own + "[")) else f" ({own})"
        raise Invalid(f"in variant {vname!r}{where}: {exc.message}", exc.line, exc.key) from None


def _variant_scenario(item: Node, vname: str, root: Node, base: Scenario, source: str | None,
                      base_warnings: set, warn: _Warnings) -> tuple[str, str, Scenario]:
    """Apply variant ``item`` to the base document and build its scenario."""
    description = "" if (n := item.get("description")) is None else _description(n)

    # The base document was validated: every task entry and obstacle has a string name.
    tasks_node = root.value["tasks"]
    entries: list[Node] = tasks_node.value
    written = [e.value["name"].value for e in entries]
    expanded = [t.name for t in base.tasks]
    entry_of: dict[str, str] = {}  # expanded name -> written name of its entry, for messages
    for w in written:
        for t in expanded:
            if t == w or t.startswith(f"{w}_"):
                entry_of.setdefault(t, w)
    known = list(dict.fromkeys(written + expanded))

    def unknown_task(tname: Any, where: Node | int | None, key: str, pool: Sequence[str]) -> NoReturn:
        fail(where, key, f"unknown task {tname!r}{did_you_mean(tname, pool)} "
              f"(tasks: {', '.join(dict.fromkeys(pool))})")

    removed_entries: set[str] = set()
    drop: list[tuple[str, Node]] = []
    if (n := item.get("remove_tasks")) is not None:
        listed: set[str] = set()
        for r in _sequence(n, "task names to remove"):
            tname = _string(r, "a task name")
            if tname in listed:
                fail(r, r.key, f"task {tname!r} is listed twice")
            listed.add(tname)
            if tname in written:
                removed_entries.add(tname)
            elif tname in expanded:
                drop.append((tname, r))
            else:
                unknown_task(tname, r, r.key, known)

    patches: dict[str, Node] = {}
    if (n := item.get("tasks")) is not None:
        _mapping(n, "task changes {task name: {key: value, ...}}")
        for tname, pnode in n.value.items():
            kline, tkey = n.key_lines[tname], n.child_key(tname)
            if tname not in written:
                if tname in expanded:
                    written_as = entry_of.get(tname)
                    whole = (f"change the entry {written_as!r}" if written_as
                             else "change the entry as written in 'tasks'")
                    fail(kline, tkey, f"task {tname!r} comes from expanding a multi-robot entry; a variant "
                          f"changes whole entries: {whole} (or use remove_tasks: [{tname}] to drop only it)")
                unknown_task(tname, kline, tkey, written)
            if tname in removed_entries:
                fail(kline, tkey, f"task {tname!r} is removed by this variant's remove_tasks; it cannot also "
                      "be changed")
            _mapping(pnode, f"changes to task {tname!r}")
            patches[tname] = pnode

    obstacles_node = root.get("obstacles")
    obstacle_patches: dict[str, Node] = {}
    if (n := item.get("obstacles")) is not None:
        _mapping(n, "obstacle changes {obstacle name: {key: value, ...}}")
        onames = [o.value["name"].value for o in obstacles_node.value] if obstacles_node is not None else []
        for oname, pnode in n.value.items():
            kline, okey = n.key_lines[oname], n.child_key(oname)
            if oname not in onames:
                if not onames:
                    fail(kline, okey, f"unknown obstacle {oname!r}: the scenario defines no obstacles")
                fail(kline, okey, f"unknown obstacle {oname!r}{did_you_mean(oname, onames)} "
                      f"(obstacles: {', '.join(onames)})")
            _mapping(pnode, f"changes to obstacle {oname!r}")
            obstacle_patches[oname] = pnode

    value, lines = dict(root.value), dict(root.key_lines)
    value.pop("variants", None)
    new_entries = []
    for entry, w in zip(entries, written):
        if w in removed_entries:
            continue
        merged = _merge_nodes(entry, patches[w]) if w in patches else entry
        assert merged is not None
        new_entries.append(merged)
    if not new_entries:
        rnode = item.value["remove_tasks"]
        fail(rnode, rnode.key, "a variant must keep at least one task; this one removes them all")
    value["tasks"] = Node("seq", new_entries, tasks_node.line, tasks_node.key)
    if obstacle_patches:
        assert obstacles_node is not None
        obstacles = []
        for o in obstacles_node.value:
            p = obstacle_patches.get(o.value["name"].value)
            merged = o if p is None else _merge_nodes(o, p)
            assert merged is not None
            obstacles.append(merged)
        value["obstacles"] = Node("seq", obstacles, obstacles_node.line, obstacles_node.key)
    if (n := item.get("simulation")) is not None:
        _mapping(n, "changes to the simulation settings")
        merged = _merge_nodes(root.value["simulation"], n)
        assert merged is not None
        value["simulation"], lines["simulation"] = merged, item.key_lines["simulation"]
    vroot = Node("map", value, root.line, root.key, lines)

    vwarn: _Warnings = []
    scenario = _build_one(vroot, base.name, source, vwarn, name_override=f"{base.name}/{vname}",
                          description_override=description or base.description, drop=drop)
    for w in vwarn:
        if w not in base_warnings:
            warn.append((w[0], w[1], f"in variant {vname!r}: {w[2]}"))
    return (vname, description, scenario)


def _build(root: Node | None, default_name: str, source: str | None, warn: _Warnings) -> Scenario:
    """The scenario of a whole document, its variants included."""
    base = _build_one(root, default_name, source, warn)
    assert root is not None
    if (node := root.get("variants")) is None:
        return base
    return dataclasses.replace(base, variants=_parse_variants(node, root, base, source, warn))

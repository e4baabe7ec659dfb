"""Building blocks of the scenario schema (pydantic v2).

Every value type of the format is an ``Annotated`` pydantic type whose
metadata is made here: :func:`number` (range and unit), :func:`integer`,
:func:`point`, :func:`name`, :func:`choice` (a name in a registry) and
:func:`one_or_list`, written as ``Annotated[float, number("radius", gt=0.0,
unit="m")]`` (the Python type first, so type checkers read the field). A key
that may be omitted but not given as ``null`` is typed ``Omittable[float]``.
Each carries its JSON Schema (type, bounds, unit in the description) and a
validator that produces teamstack's messages ("expected a number > 0 [m], got
-0.5") instead of pydantic's. :class:`Section` is the base of every mapping
of the format: it rejects unknown keys with a did-you-mean and reports
missing required keys, naming the section ("in a circle task").

Errors are raised as :func:`error` (a ``PydanticCustomError`` of type
``teamstack`` whose context holds the message and, for a key of the mapping
being checked, that key), so the loader can put each one at its file line.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Iterable, Iterator, Optional, Sequence, TypeVar, Union

from annotated_types import GroupedMetadata
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainValidator, ValidationError, WithJsonSchema
from pydantic import model_validator
from pydantic_core import PydanticCustomError

from .facts import MAX_MAGNITUDE, MAX_NAME_LENGTH
from .yamltree import REMOVED, describe, did_you_mean

__all__ = ["error", "Section", "Meta", "Omittable", "number", "integer", "point", "vector", "name", "text", "choice",
           "one_or_list", "a", "fmt", "ERROR_TYPE", "explain", "validated_by"]

ERROR_TYPE = "teamstack"

T = TypeVar("T")

# A key that may be omitted (default None) but not written as null: Omittable[float] is Optional[float] to a
# type checker and float to pydantic (its validator refuses null, the JSON Schema shows the value type only, and
# an omitted key keeps its default None, which pydantic does not validate).
if TYPE_CHECKING:
    Omittable = Union[T, None]
else:
    class _Omittable:
        def __getitem__(self, t: Any) -> Any:
            return t

    Omittable = _Omittable()


class Meta(GroupedMetadata):
    """The pydantic metadata of one value type (its ``Field``, validator and JSON Schema), used as
    ``Annotated[<type>, meta]``."""

    def __init__(self, *items: Any) -> None:
        self.items = items

    def __iter__(self) -> Iterator[Any]:
        return iter(self.items)


def error(message: str, *at: Any) -> PydanticCustomError:
    """A schema error; ``at`` are keys below the value being validated (a missing or unknown key)."""
    return PydanticCustomError(ERROR_TYPE, "{message}", {"message": message, "at": at})


def explain(err: Any) -> tuple[str, tuple[Any, ...], tuple[Any, ...]]:
    """The message of one pydantic error (``ValidationError.errors()[0]``), the location of the value it is
    about and the keys below that value (a missing or unknown key)."""
    ctx = err.get("ctx") or {}
    if err["type"] == ERROR_TYPE:
        return ctx["message"], tuple(err["loc"]), tuple(ctx.get("at", ()))
    # pydantic's own checks (the format's types make these rare): its message, our location
    if err["type"] == "missing":
        return f"missing required key {err['loc'][-1]!r}", tuple(err["loc"][:-1]), tuple(err["loc"][-1:])
    return f"{err['msg'][:1].lower()}{err['msg'][1:]}, got {describe(err.get('input'))}", tuple(err["loc"]), ()


TAG_KEYS = ("kind", "model", "type")
"""The keys that tell the members of a union apart (task kind, robot model, gain type): pydantic puts the
tag's value in the location of an error inside a tagged mapping."""


def _keys_below(data: Any, loc: Sequence[Any]) -> list[Any]:
    """The steps of ``loc`` that are keys and indices of ``data`` (without union tags and schema labels)."""
    out: list[Any] = []
    tagged = False
    for step in loc:
        if isinstance(step, bool):
            continue
        if isinstance(data, dict) and not tagged and any(data.get(k) == step for k in TAG_KEYS):
            tagged = True
            continue
        tagged = False
        if isinstance(data, dict) and step in data:
            data = data[step]
            out.append(step)
        elif isinstance(data, list) and isinstance(step, int) and 0 <= step < len(data):
            data = data[step]
            out.append(step)
    return out


def validated_by(pick: Callable[[Any], Any]) -> PlainValidator:
    """Validation of a value by the model class ``pick(value)`` returns, looked up (imported, built) when a
    value is first validated rather than when the model holding the field is built: the ``sweep:`` block of a
    scenario file, whose model lives in teamstack.sweep.spec. An error keeps its message and its location:
    the keys below the value go into the error's ``at``, as for an error of the value itself."""
    def check(v: Any) -> Any:
        model = pick(v)
        try:
            return model.model_validate(v)
        except ValidationError as exc:
            message, loc, at = explain(exc.errors()[0])
            raise error(message, *_keys_below(v, loc), *at) from None
    return PlainValidator(check)


def a(word: str) -> str:
    """Indefinite article for ``word``."""
    return "an" if word[:1].lower() in "aeiou" else "a"


def fmt(x: float) -> str:
    """Compact number formatting for messages."""
    return f"{x:g}"


# --------------------------------------------------------------------------
# Scalars
# --------------------------------------------------------------------------


def _range_text(gt: float | None, ge: float | None, le: float | None = None) -> str:
    if gt is not None:
        out = f"a number > {fmt(gt)}"
    elif ge is not None:
        out = f"a number >= {fmt(ge)}"
    else:
        out = "a number"
    return out + (f" and <= {fmt(le)}" if le is not None else "")


def check_number(v: Any, *, gt: float | None = None, ge: float | None = None, le: float | None = None,
                 unit: str = "") -> float:
    """``v`` as a finite float in range, or a schema error saying what was expected."""
    expected = _range_text(gt, ge, le) + (f" [{unit}]" if unit else "")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        hint = ""
        if isinstance(v, str):
            try:
                float(v)
                hint = " (numbers must not be quoted)"
            except ValueError:
                pass
        raise error(f"expected {expected}, got {describe(v)}{hint}")
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise error(f"expected a finite number, got {describe(v)}")
    if (gt is not None and not x > gt) or (ge is not None and not x >= ge) or (le is not None and not x <= le):
        raise error(f"expected {expected}, got {fmt(x)}")
    if abs(x) > MAX_MAGNITUDE:
        raise error(f"expected a number of magnitude at most {fmt(MAX_MAGNITUDE)}"
                    f"{f' [{unit}]' if unit else ''}, got {fmt(x)}")
    return x


def _doc(description: str, unit: str) -> str:
    return f"{description} [{unit}]" if unit and description else (description or (f"[{unit}]" if unit else ""))


def number(description: str = "", *, gt: float | None = None, ge: float | None = None, le: float | None = None,
           unit: str = "", nullable: bool = False) -> Meta:
    """A finite number in range, with its unit (``[m]``) in messages and in the schema.

    ``nullable``: ``null`` is accepted too (and means "none"); the field is then ``Optional[float]``.
    """
    extra: Optional[dict[str, Any]] = {"unit": unit} if unit else None

    def check(v: Any) -> Any:
        if nullable and v is None:
            return None
        return check_number(v, gt=gt, ge=ge, le=le, unit=unit)

    if nullable:  # bounds apply to numbers only (JSON Schema keywords ignore null)
        nullable_extra: dict[str, Any] = dict(extra or {})
        nullable_extra.update((k, v) for k, v in (("exclusiveMinimum", gt), ("minimum", ge), ("maximum", le))
                              if v is not None)
        return Meta(BeforeValidator(check),
                    Field(description=_doc(description, unit) or None, json_schema_extra=nullable_extra or None))
    return Meta(Field(gt=gt, ge=ge, le=le, description=_doc(description, unit) or None, json_schema_extra=extra),
                BeforeValidator(check))


def check_integer(v: Any, *, ge: int | None = None, le: int | None = None, hint: str = "") -> int:
    expected = "an integer" + (f" >= {ge}" if ge is not None else "") + (f" and <= {le}" if le is not None else "")
    expected += hint
    if isinstance(v, bool) or not isinstance(v, int):
        raise error(f"expected {expected}, got {describe(v)}")
    if (ge is not None and v < ge) or (le is not None and v > le):
        raise error(f"expected {expected}, got {v}")
    return int(v)


def integer(description: str = "", *, ge: int | None = None, le: int | None = None, hint: str = "") -> Meta:
    """An integer (not a bool, not a float) in range (an ``int`` field)."""
    return Meta(Field(ge=ge, le=le, description=description or None),
                BeforeValidator(lambda v: check_integer(v, ge=ge, le=le, hint=hint)))


def check_vector(v: Any, lengths: Sequence[int], what: str, *, ge: float | None = None,
                 unit: str = "") -> tuple[float, ...]:
    shape = " or ".join(f"[{', '.join(['x', 'y', 'theta'][:n])}]" if what == "pose" else f"{n} numbers"
                        for n in lengths)
    if not isinstance(v, (list, tuple)) or len(v) not in lengths:
        raise error(f"expected {what} as {shape}, got {describe(v)}")
    out = []
    for i, item in enumerate(v):
        try:
            out.append(check_number(item, ge=ge))
        except PydanticCustomError as exc:
            raise error(exc.context["message"], i) from None  # type: ignore[index]
    return tuple(out)


def vector(what: str, lengths: Sequence[int] = (2,), description: str = "", *, ge: float | None = None,
           unit: str = "") -> Meta:
    """A list of numbers of one of the allowed lengths (a point, a pose): a ``tuple[float, ...]`` field."""
    item: dict[str, Any] = {"type": "number"}
    if ge is not None:
        item["minimum"] = ge
    schema: dict[str, Any] = {"type": "array", "items": item, "minItems": min(lengths),
                              "maxItems": max(lengths)}
    if description or unit:
        schema["description"] = _doc(description, unit)
    if unit:
        schema["unit"] = unit
    return Meta(BeforeValidator(lambda v: check_vector(v, lengths, what, ge=ge)), WithJsonSchema(schema))


def point(what: str = "a point [x, y]", description: str = "", unit: str = "m") -> Meta:
    """An (x, y) pair."""
    return vector(what, (2,), description, unit=unit)


def check_name(v: Any, what: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise error(f"expected a non-empty string ({what} name), got {describe(v)}")
    if len(v) > MAX_NAME_LENGTH:
        raise error(f"expected {a(what)} {what} name of at most {MAX_NAME_LENGTH} characters, "
                    f"got one of {len(v)}")
    return v


def name(what: str, description: str = "") -> Meta:
    """A non-empty name of at most MAX_NAME_LENGTH characters (a ``str`` field)."""
    return Meta(Field(min_length=1, max_length=MAX_NAME_LENGTH, description=description or None),
                BeforeValidator(lambda v: check_name(v, what)))


def check_text(v: Any, what: str) -> str:
    if not isinstance(v, str):
        raise error(f"expected a string ({what}), got {describe(v)}")
    return v


def text(what: str, description: str = "") -> Meta:
    """Free text (a ``str`` field)."""
    return Meta(BeforeValidator(lambda v: check_text(v, what)), Field(description=description or None))


def check_choice(v: Any, choices: Callable[[], Sequence[str]], what: str) -> str:
    pool = list(choices())
    if not isinstance(v, str):
        raise error(f"expected {a(what)} {what} (one of: {', '.join(pool)}), got {describe(v)}")
    if v not in pool:
        raise error(f"unknown {what} {v!r}{did_you_mean(v, pool)} (valid: {', '.join(pool)})")
    return v


def choice(choices: Callable[[], Sequence[str]], what: str, description: str = "") -> Meta:
    """A name among ``choices()`` (read when the schema is built and at each check): a ``str`` field."""
    schema: dict[str, Any] = {"type": "string", "enum": list(choices())}
    if description:
        schema["description"] = description
    return Meta(BeforeValidator(lambda v: check_choice(v, choices, what)), WithJsonSchema(schema))


def check_names(v: Any, what: str, *, empty: str) -> tuple[str, ...]:
    items = v if isinstance(v, list) else [v]
    if not items:
        raise error(empty)
    out = []
    for i, item in enumerate(items):
        if not isinstance(item, str) or not item.strip():
            err = error(f"expected {what}, got {describe(item)}")
            if isinstance(v, list):
                err = error(f"expected {what}, got {describe(item)}", i)
            raise err
        out.append(item)
    return tuple(out)


def one_or_list(what: str, description: str = "", *, empty: str = "expected at least one name, got an empty list"
                ) -> Meta:
    """One name or a list of names (a ``tuple[str, ...]`` field)."""
    schema: dict[str, Any] = {"anyOf": [{"type": "string"},
                                        {"type": "array", "items": {"type": "string"}, "minItems": 1}]}
    if description:
        schema["description"] = description
    return Meta(BeforeValidator(lambda v: check_names(v, what, empty=empty)), WithJsonSchema(schema))


def sequence(what: str, *, empty: str | None = None) -> Callable[[Any], Any]:
    """Before-validator of a list field: a list (non-empty when ``empty`` is the message)."""
    def check(v: Any) -> Any:
        if not isinstance(v, list):
            raise error(f"expected {what} (a list), got {describe(v)}")
        if empty is not None and not v:
            raise error(empty)
        return v
    return check


def mapping_of(what: str, *, empty: str | None = None) -> Callable[[Any], Any]:
    """Before-validator of a mapping field whose keys are names (variant patches, targets)."""
    def check(v: Any) -> Any:
        if not isinstance(v, dict):
            raise error(f"expected {what}, got {describe(v)}")
        v = {k: x for k, x in v.items() if x is not REMOVED}
        if empty is not None and not v:
            raise error(empty)
        return v
    return check


# --------------------------------------------------------------------------
# Mappings
# --------------------------------------------------------------------------


class Section(BaseModel):
    """A mapping of the format: known keys only, required keys present.

    Subclasses set ``what`` (used in "unknown key 'x' in <what>") and, when
    the mapping has a longer description for "expected <expect> (a mapping
    ...)", ``expect``. :meth:`elsewhere` maps keys that belong to a sibling
    (another task kind, another gain type) to an explanation.
    """

    # defer_build: a model's validator is built on its first use (by itself or inside the model that holds
    # it), not when its class is defined, so importing the format builds nothing.
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, defer_build=True)

    what: ClassVar[str] = "a mapping"
    expect: ClassVar[str | None] = None
    required_keys: ClassVar[tuple[str, ...] | None] = None
    """Keys that must be given (default: the fields without a default)."""

    @classmethod
    def keys(cls) -> list[str]:
        """The keys of this mapping, in schema order."""
        return [f.alias or n for n, f in cls.model_fields.items()]

    @classmethod
    def elsewhere(cls) -> dict[str, str]:
        return {}

    @classmethod
    def required(cls, data: dict[Any, Any]) -> Iterable[str]:
        if cls.required_keys is not None:
            return cls.required_keys
        return [f.alias or n for n, f in cls.model_fields.items() if f.is_required()]

    @classmethod
    def missing_message(cls, key: str, data: dict[Any, Any]) -> str:
        return f"missing required key {key!r} in {cls.what}"

    @model_validator(mode="before")
    @classmethod
    def _check_keys(cls, data: Any) -> Any:
        if isinstance(data, BaseModel):
            return data
        if not isinstance(data, dict):
            raise error(f"expected {cls.expect or cls.what} (a mapping of keys to values), got {describe(data)}")
        allowed = cls.keys()
        for k in data:
            if k in allowed:
                continue
            hints = cls.elsewhere()
            if isinstance(k, str) and k in hints:
                raise error(hints[k], k)
            shown = repr(k) if isinstance(k, str) else f"{k!r} (a {type(k).__name__})"
            raise error(f"unknown key {shown} in {cls.what}{did_you_mean(k, allowed)} "
                        f"(valid keys: {', '.join(allowed)})", k)
        data = {k: v for k, v in data.items() if v is not REMOVED}
        for k in cls.required(data):
            if k not in data:
                raise error(cls.missing_message(k, data), k)
        return data

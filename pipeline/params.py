"""Typed parameters: ``params.yaml`` sections validated before any work starts.

Every section is a frozen pydantic model that forbids unknown keys. Loading turns
pydantic's errors into one :class:`ConfigError` whose lines name the dotted key path,
the offending value and what was expected (with a did-you-mean for unknown keys), so
``outcome run`` and ``dvc repro`` stop with a readable message and a non-zero exit.

Overrides use the dotted paths of ``params.yaml``: ``--set tasks.cuboid_placement.episodes=100``.
"""

from __future__ import annotations

import hashlib
import json
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError

from pipeline.errors import ConfigError
from pipeline.registry import did_you_mean

M = TypeVar("M", bound=BaseModel)


class Section(BaseModel):
    """Base of every parameter section: frozen, unknown keys forbidden."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _ordered_within(lo: float, hi: float):
    def check(value: tuple[float, float]) -> tuple[float, float]:
        a, b = value
        if a > b:
            raise ValueError(f"min {a} is above max {b}; expected [min, max] with min <= max")
        if a < lo or b > hi:
            raise ValueError(f"[{a}, {b}] must lie within [{lo}, {hi}]")
        return value

    return check


def FloatRange(lo: float, hi: float) -> Any:  # noqa: N802 - reads as a type in annotations
    """A ``[min, max]`` pair of floats with ``lo <= min <= max <= hi``."""
    return Annotated[tuple[float, float], AfterValidator(_ordered_within(lo, hi))]


def IntRange(lo: int, hi: int) -> Any:  # noqa: N802
    """A ``[min, max]`` pair of integers with ``lo <= min <= max <= hi``."""
    return Annotated[tuple[int, int], AfterValidator(_ordered_within(lo, hi))]


def with_keys(section: M, keys: Mapping[str, Any]) -> M:
    """``section`` with some of its keys replaced by ``keys``, validated as a whole.

    The per-task overrides (``preprocess.task_bitmap``, ``render.task_viewpoint``) are such
    partial sections. Raises ``ValueError`` naming each bad key and what was expected, so a
    pydantic validator can re-raise it under the override's own key path.
    """
    try:
        return type(section)(**{**section.model_dump(), **keys})
    except ValidationError as error:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in error.errors())
        raise ValueError(problems) from None


def _unwrap(annotation: Any) -> Any:
    """The model class inside ``Optional[...]`` / ``Annotated[...]``, or the annotation."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _unwrap(typing.get_args(annotation)[0])
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        models = [a for a in typing.get_args(annotation) if isinstance(a, type) and issubclass(a, BaseModel)]
        return models[0] if models else annotation
    return annotation


def _known_keys(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Field names of the (sub)model that ``loc`` (minus its last element) points into."""
    current: Any = model
    for part in loc[:-1]:
        if not (isinstance(current, type) and issubclass(current, BaseModel)):
            return []
        field = current.model_fields.get(str(part))
        if field is None:
            return []
        current = _unwrap(field.annotation)
    if isinstance(current, type) and issubclass(current, BaseModel):
        return list(current.model_fields)
    return []


def _format_errors(model: type[BaseModel], error: ValidationError, source: str) -> str:
    lines = []
    for item in error.errors():
        loc = tuple(item["loc"])
        given = item.get("input")
        if loc and isinstance(given, Mapping) and given.get("kind") == loc[-1] and item["type"] != "union_tag_invalid":
            loc = loc[:-1]  # a tagged union's tag (the value's own 'kind'), not a key of params.yaml
        key = ".".join(str(p) for p in loc) or "<root>"
        if item["type"] == "extra_forbidden":
            known = _known_keys(model, loc)
            hint = did_you_mean(str(loc[-1]), known)
            lines.append(f"  {key}: unknown key.{hint} Allowed keys here: {', '.join(known)}.")
            continue
        message = item["msg"].removeprefix("Value error, ")
        lines.append(f"  {key} = {item.get('input')!r}: {message}")
    plural = "s" if len(lines) > 1 else ""
    return f"{source}: invalid parameter{plural}:\n" + "\n".join(lines)


def validate(model: type[M], raw: Mapping[str, Any], source: str = "params.yaml") -> M:
    """Validate ``raw`` against ``model``; errors become one :class:`ConfigError`."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{source}: expected a mapping of sections, found {type(raw).__name__}")
    try:
        return model.model_validate(dict(raw))
    except ValidationError as error:
        raise ConfigError(_format_errors(model, error, source)) from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``a.b.c=VALUE`` into its key path and a YAML-parsed value."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE with a dotted key, e.g. simulate.seed=3")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as error:
        raise ConfigError(f"--set {text!r}: the value is not valid YAML ({error})") from None
    return key.strip().split("."), parsed


def apply_overrides(raw: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """A deep copy of ``raw`` with each ``KEY=VALUE`` override set (keys validated later)."""
    result: dict[str, Any] = json.loads(json.dumps(raw))
    for text in overrides:
        path, value = parse_override(text)
        node = result
        for part in path[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = {}
                node[part] = child
            node = child
        node[path[-1]] = value
    return result


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping, with file-naming errors."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: parameter file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder; expected a parameter file (YAML), "
                          f"e.g. {Path(path) / 'params.yaml'}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file; expected a parameter file (YAML)") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML: {error}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, found {type(data).__name__}")
    return data


def load(model: type[M], path: Path, overrides: Iterable[str] = ()) -> M:
    """Read ``path``, apply ``overrides`` and validate against ``model``."""
    raw = apply_overrides(read_yaml(path), overrides)
    return validate(model, raw, source=str(path))


def params_hash(*sections: Any) -> str:
    """Stable hash (sha256, 16 hex digits) of the resolved sections that shape an artefact
    (pydantic sections, :class:`ParamsView` s or mappings)."""
    dumped = [dict(s) if isinstance(s, Mapping) else s.model_dump(mode="json") for s in sections]
    payload = json.dumps(dumped, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


class UndeclaredParamError(RuntimeError):
    """A stage read a params key that its declaration does not list (a bug in the stage or its declaration)."""


class ParamsView:
    """The keys of a params tree that a stage declared it reads, and nothing else.

    ``declared`` holds dotted keys (``render``, ``simulate.seed``, ``tasks.stacking.render``).
    Reading a declared key gives its real value (a section, a mapping, a number); reading a
    key above declared ones gives a view of those below it; reading any other key raises
    :class:`UndeclaredParamError`, so a stage cannot depend on a parameter that ``dvc.yaml``
    does not track for it. :meth:`model_dump` gives the declared part as plain data (what
    :func:`params_hash` hashes).
    """

    __slots__ = ("_node", "_declared", "_path", "_owner")

    def __init__(self, node: Any, declared: Iterable[str], owner: str = "the stage", _path: tuple[str, ...] = ()):
        self._node = node
        self._declared = tuple(tuple(k.split(".")) for k in declared)
        self._path = _path
        self._owner = owner

    def _child(self, name: str, value: Any) -> Any:
        path = (*self._path, name)
        if any(path[: len(key)] == key for key in self._declared):
            return value
        below = tuple(".".join(key) for key in self._declared if key[: len(path)] == path and len(key) > len(path))
        if below:
            return ParamsView(value, below, self._owner, path)
        known = ", ".join(".".join(k) for k in self._declared)
        raise UndeclaredParamError(f"{self._owner} read params key {'.'.join(path)!r}, which its declaration does not "
                                   f"list (it reads: {known}); declare it in its DvcStage params")

    def _keys(self) -> list[str]:
        depth = len(self._path)
        return list(dict.fromkeys(key[depth] for key in self._declared if key[:depth] == self._path))

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return self._child(name, getattr(self._node, name))

    def __getitem__(self, name: str) -> Any:
        return self._child(name, self._node[name])

    def get(self, name: str, default: Any = None) -> Any:
        return self[name] if name in self._node and name in self._keys() else self._child(name, default)

    def __contains__(self, name: object) -> bool:
        if name not in self._keys():
            self._child(str(name), None)  # raises: asking about an undeclared key reads it
        return name in self._node

    def model_dump(self, mode: str = "json") -> dict[str, Any]:
        """The declared keys below this view, as plain data."""
        dumped = {}
        for name in self._keys():
            value = self[name] if isinstance(self._node, Mapping) else getattr(self, name)
            if isinstance(value, (ParamsView, BaseModel)):
                dumped[name] = value.model_dump(mode=mode)
            elif isinstance(value, Mapping):
                dumped[name] = {k: (v.model_dump(mode=mode) if isinstance(v, BaseModel) else v) for k, v in value.items()}
            else:
                dumped[name] = value
        return dumped

    def __repr__(self) -> str:
        return f"ParamsView({'.'.join(self._path) or '<root>'}: {', '.join(self._keys())})"

"""Corrective actions: ``labels/<task>.yaml`` (mode key -> action), written by labellers.

The file is git-tracked and edited by hand or with ``outcome label``, which keeps its
comments and order. A mode maps to the labeller's words, or to a mapping of the words
and the corrective-action primitive (:data:`stages.actions.PRIMITIVES`) that does them,
the one stage ``actions`` measures::

    outside-below-rim: regrasp and place
    inside-above-rim:
      action: push towards the centre of the container
      primitive: push_towards_centre

Stage ``labels`` checks the file against the mode catalogue: a label whose key no longer
exists (an *orphan*) fails the pipeline, or warns when ``labels.orphans`` is ``warn``;
modes without a label are listed in the summary. A primitive the registry does not know,
or one the task does not try (``actions.candidates.<task>``), fails it. Nothing is
dropped silently. It writes ``datasets/<task>/modes/actions.json`` for the later stages.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap
from ruamel.yaml.error import YAMLError

from pipeline.atomic import atomic_path
from pipeline.errors import InputError, StageError
from pipeline.provenance import file_digest
from pipeline.registry import did_you_mean
from pipeline.stage import StageContext
from stages.actions import PRIMITIVES
from stages.modes.catalogue import mode_keys, read_catalogue

STAGE = "labels"
UNLABELLED = "UNLABELLED"
LABEL_KEYS = ("action", "primitive")


@dataclass(frozen=True)
class Label:
    """A mode's corrective action: the labeller's words and the primitive that does them (or None)."""

    action: str
    primitive: str | None = None


def _yaml() -> YAML:
    yaml = YAML()  # round-trip mode: comments, order and quoting survive an edit
    yaml.preserve_quotes = True
    yaml.indent(mapping=2, sequence=4, offset=2)
    return yaml


def _entry(path: Path, key: str, value: Any) -> Label:
    """One mode's label from its YAML value: a string, or a mapping of ``action`` and ``primitive``."""
    if isinstance(value, dict):
        unknown = [str(k) for k in value if k not in LABEL_KEYS]
        if unknown:
            raise InputError(f"{path}: mode {key!r}: unknown key {unknown[0]!r}; a label maps "
                             f"{' and '.join(LABEL_KEYS)}")
        action, primitive = value.get("action"), value.get("primitive")
        if primitive is not None and (not isinstance(primitive, str) or not primitive.strip()):
            raise InputError(f"{path}: mode {key!r}: primitive {primitive!r}; expected a primitive's name")
        primitive = primitive.strip() if primitive is not None else None
    else:
        action, primitive = value, None
    if not isinstance(action, str) or not action.strip():
        raise InputError(f"{path}: mode {key!r} maps to {action!r}; expected a non-empty corrective action")
    return Label(action.strip(), primitive)


def read_label_entries(path: Path) -> dict[str, Label]:
    """Mode key -> :class:`Label`; a missing file is an empty mapping."""
    path = Path(path)
    if not path.exists():
        return {}
    try:
        data = _yaml().load(path.read_text())
    except YAMLError as error:
        raise InputError(f"{path}: not valid YAML: {error}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping 'mode key: corrective action', found {type(data).__name__}")
    return {str(key): _entry(path, str(key), value) for key, value in data.items()}


def read_labels(path: Path) -> dict[str, str]:
    """Mode key -> corrective action (the labeller's words); a missing file is an empty mapping."""
    return {key: label.action for key, label in read_label_entries(path).items()}


def check_labels(labels: dict[str, Any], keys: list[str]) -> tuple[list[str], list[str]]:
    """(orphans: labelled keys that are not modes, unlabelled: modes without a label)."""
    return [k for k in labels if k not in keys], [k for k in keys if k not in labels]


def check_primitive(path: Path, key: str, primitive: str, task: str, candidates: Sequence[str]) -> None:
    """That ``primitive``, the label of mode ``key`` in ``path``, is registered and one of the task's
    ``candidates`` (``actions.candidates.<task>``), else an :class:`InputError` naming both."""
    known = PRIMITIVES.names()
    if primitive not in PRIMITIVES:
        raise InputError(f"{path}: mode {key!r}: unknown primitive {primitive!r}.{did_you_mean(primitive, known)} "
                         f"Known primitives: {', '.join(known)}")
    if primitive not in candidates:
        listed = ", ".join(candidates) if candidates else "none"
        raise InputError(f"{path}: mode {key!r}: primitive {primitive!r} is not a candidate of {task}, so it is never "
                         f"measured (actions.candidates.{task} in params.yaml lists: {listed}); add it there or "
                         "choose a listed one")


def check_primitives(path: Path, labels: dict[str, Label], task: str, candidates: Sequence[str]) -> None:
    """:func:`check_primitive` for every label of ``labels`` (read from ``path``) that names a primitive."""
    for key, label in labels.items():
        if label.primitive is not None:
            check_primitive(path, key, label.primitive, task, candidates)


def set_label(path: Path, keys: list[str], key: str, action: str, primitive: str | None = None,
              task: str = "", candidates: Sequence[str] = ()) -> None:
    """Set ``key``'s action in the labels file, keeping its comments and order. With ``primitive``
    (checked against the registry and ``candidates``, the task's ``actions.candidates``) the
    label becomes the mapping ``{action, primitive}``; without, plain text."""
    if key not in keys:
        raise InputError(f"unknown mode {key!r}.{did_you_mean(key, keys)} Known modes: {', '.join(keys)}")
    if not action.strip():
        raise InputError(f"the corrective action for {key!r} is empty")
    path = Path(path)
    if primitive is not None:
        check_primitive(path, key, primitive, task, candidates)
    read_label_entries(path)  # validates what is there before editing it
    yaml = _yaml()
    data = yaml.load(path.read_text()) if path.exists() else None
    if data is None:
        data = CommentedMap()
    value: Any = action.strip()
    if primitive is not None:
        value = CommentedMap()
        value["action"] = action.strip()
        value["primitive"] = primitive
    _replace_keeping_comments(data, key, value)
    with atomic_path(path) as tmp, open(tmp, "w") as handle:
        yaml.dump(data, handle)


def _replace_keeping_comments(data: CommentedMap, key: str, value: Any) -> None:
    """``data[key] = value``, keeping the comment lines that followed the old value (ruamel
    holds the comments before the next key there: on the key, or on a mapping's last key)."""
    old = data.get(key)
    holder, last = (old.ca.items, list(old)[-1]) if isinstance(old, CommentedMap) and len(old) else (data.ca.items, key)
    after = holder.pop(last, None)
    data[key] = value
    if after is None or len(after) < 3 or after[2] is None:
        return
    if isinstance(value, CommentedMap):
        value.ca.items[list(value)[-1]] = [None, None, after[2], None]
    else:
        data.ca.items[key] = [None, None, after[2], None]


def run(ctx: StageContext) -> dict[str, Any]:
    paths = ctx.paths
    catalogue = read_catalogue(paths.modes_dir / "modes.json")
    keys = mode_keys(catalogue)
    labels = read_label_entries(paths.labels)
    check_primitives(paths.labels, labels, ctx.task, tuple(ctx.params.actions.candidates.get(ctx.task, ())))
    orphans, unlabelled = check_labels(labels, keys)
    if orphans and ctx.params.labels.orphans == "fail":
        raise StageError(
            f"{paths.labels}: labels for modes that no longer exist: {', '.join(orphans)}. Current modes: "
            f"{', '.join(keys)}. Re-key them (outcome label) or set labels.orphans: warn"
        )
    actions = {"task": ctx.task, "actions": {k: labels[k].action if k in labels else None for k in keys},
               "primitives": {k: labels[k].primitive if k in labels else None for k in keys},
               "unlabelled": unlabelled, "orphans": orphans,
               "labels_sha256": file_digest(paths.labels) if paths.labels.exists() else None}
    with atomic_path(paths.modes_dir / "actions.json") as tmp:
        tmp.write_text(json.dumps(actions, indent=2))
    summary: dict[str, Any] = {k: _shown(labels[k]) if k in labels else UNLABELLED for k in keys}
    if unlabelled:
        summary["unlabelled modes"] = ", ".join(unlabelled)
    if orphans:
        summary["WARNING orphaned labels"] = ", ".join(orphans)
    summary["written to"] = str(paths.modes_dir / "actions.json")
    return summary


def _shown(label: Label) -> str:
    return label.action if label.primitive is None else f"{label.action} ({label.primitive})"

"""Corrective actions: ``labels/<task>.yaml`` (mode key -> action), written by labellers.

The file is git-tracked and edited by hand or with ``outcome label``, which keeps its
comments and order. Stage ``labels`` checks it against the mode catalogue: a label whose
key no longer exists (an *orphan*) fails the pipeline, or warns when ``labels.orphans``
is ``warn``; modes without a label are listed in the summary. Nothing is dropped
silently. It writes ``datasets/<task>/modes/actions.json`` for the later stages.
"""

from __future__ import annotations

import json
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
from stages.modes.catalogue import mode_keys, read_catalogue

STAGE = "labels"
UNLABELLED = "UNLABELLED"


def _yaml() -> YAML:
    yaml = YAML()  # round-trip mode: comments, order and quoting survive an edit
    yaml.preserve_quotes = True
    yaml.indent(mapping=2, sequence=4, offset=2)
    return yaml


def read_labels(path: Path) -> dict[str, str]:
    """Mode key -> corrective action; a missing file is an empty mapping."""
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
    labels = {}
    for key, action in data.items():
        if not isinstance(action, str) or not action.strip():
            raise InputError(f"{path}: mode {key!r} maps to {action!r}; expected a non-empty corrective action")
        labels[str(key)] = action.strip()
    return labels


def check_labels(labels: dict[str, str], keys: list[str]) -> tuple[list[str], list[str]]:
    """(orphans: labelled keys that are not modes, unlabelled: modes without a label)."""
    return [k for k in labels if k not in keys], [k for k in keys if k not in labels]


def set_label(path: Path, keys: list[str], key: str, action: str) -> None:
    """Set ``key``'s action in the labels file, keeping its comments and order."""
    if key not in keys:
        raise InputError(f"unknown mode {key!r}.{did_you_mean(key, keys)} Known modes: {', '.join(keys)}")
    if not action.strip():
        raise InputError(f"the corrective action for {key!r} is empty")
    path = Path(path)
    read_labels(path)  # validates what is there before editing it
    yaml = _yaml()
    data = yaml.load(path.read_text()) if path.exists() else None
    if data is None:
        data = CommentedMap()
    data[key] = action.strip()
    with atomic_path(path) as tmp, open(tmp, "w") as handle:
        yaml.dump(data, handle)


def run(ctx: StageContext) -> dict[str, Any]:
    paths = ctx.paths
    catalogue = read_catalogue(paths.modes_dir / "modes.json")
    keys = mode_keys(catalogue)
    labels = read_labels(paths.labels)
    orphans, unlabelled = check_labels(labels, keys)
    if orphans and ctx.params.labels.orphans == "fail":
        raise StageError(
            f"{paths.labels}: labels for modes that no longer exist: {', '.join(orphans)}. Current modes: "
            f"{', '.join(keys)}. Re-key them (outcome label) or set labels.orphans: warn"
        )
    actions = {"task": ctx.task, "actions": {k: labels.get(k) for k in keys}, "unlabelled": unlabelled,
               "orphans": orphans, "labels_sha256": file_digest(paths.labels) if paths.labels.exists() else None}
    with atomic_path(paths.modes_dir / "actions.json") as tmp:
        tmp.write_text(json.dumps(actions, indent=2))
    summary: dict[str, Any] = {k: labels.get(k, UNLABELLED) for k in keys}
    if unlabelled:
        summary["unlabelled modes"] = ", ".join(unlabelled)
    if orphans:
        summary["WARNING orphaned labels"] = ", ".join(orphans)
    summary["written to"] = str(paths.modes_dir / "actions.json")
    return summary


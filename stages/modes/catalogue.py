"""The mode catalogue ``datasets/<task>/modes/modes.json``: read with checks, write atomically."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pipeline.atomic import atomic_path
from pipeline.errors import SchemaError
from schemas.modes import MODES_JSON_SCHEMA, MODES_JSON_VERSION


def read_catalogue(path: Path) -> dict[str, Any]:
    """The catalogue at ``path``; a missing, unreadable or other-version file is a SchemaError."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(f"{path}: no mode catalogue; run the modes stage first (outcome run modes --task TASK)")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise SchemaError(f"{path}: not a readable mode catalogue ({error})") from None
    found = (data.get("schema"), data.get("version")) if isinstance(data, dict) else (None, None)
    if found != (MODES_JSON_SCHEMA, MODES_JSON_VERSION):
        raise SchemaError(
            f"{path}: found schema {found[0]}@{found[1]}, expected {MODES_JSON_SCHEMA}@{MODES_JSON_VERSION}; "
            "rebuild it with outcome run modes"
        )
    return data


def write_catalogue(path: Path, catalogue: dict[str, Any]) -> None:
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(json.dumps({"schema": MODES_JSON_SCHEMA, "version": MODES_JSON_VERSION, **catalogue}, indent=2))


def mode_keys(catalogue: dict[str, Any]) -> list[str]:
    """Every key an image or placement can take, ``success`` first (noise is not a mode)."""
    return ["success", *(m["key"] for m in catalogue["modes"])]

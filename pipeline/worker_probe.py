"""What a dask worker runs the project with: Python, package versions and the project's code.

:func:`environment` is sent to every worker by value (it imports only the standard
library), so it runs even on a worker that lacks the project's packages, and reports what
the worker would import: the Python version, the version of every named distribution
(``None`` when missing), a sha256 of every ``.py`` file of the named packages (an
empty mapping for a package that is missing) and the project modules it has imported
whose files changed after it started. :func:`differences` compares two such
reports, so a stage fails before its first shard when a worker would compute other bytes.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any

PROJECT_PACKAGES = ("cli", "pipeline", "schemas", "stages")  # the project's own top-level packages


def environment(distributions: tuple[str, ...], packages: tuple[str, ...]) -> dict[str, Any]:
    """This process's Python version, the versions of ``distributions`` and the code of ``packages``.

    Returns:
        ``{"python": "3.11.9", "distributions": {name: version or None},
        "code": {package: {relative path: sha256}}, "changed_since_start": [module name]}``;
        the paths are POSIX paths relative to the folder holding the package, e.g.
        ``pipeline/runner.py``.
    """
    versions: dict[str, str | None] = {}
    for name in distributions:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    code: dict[str, dict[str, str]] = {}
    for package in packages:
        files: dict[str, str] = {}
        spec = importlib.util.find_spec(package)
        for location in (spec.submodule_search_locations or []) if spec else []:
            folder = Path(location)
            for path in sorted(folder.rglob("*.py")):
                relative = path.relative_to(folder.parent).as_posix()
                files.setdefault(relative, hashlib.sha256(path.read_bytes()).hexdigest())
        code[package] = files
    return {"python": platform.python_version(), "distributions": versions, "code": code,
            "changed_since_start": _changed_since_start(packages)}


def _changed_since_start(packages: tuple[str, ...]) -> list[str]:
    """The project modules this process has imported whose files changed after it started: the
    code on disk is not the code it runs (a long-lived worker after a ``git pull``)."""
    try:
        import psutil  # a dependency of dask.distributed, so present wherever a worker runs

        started = psutil.Process().create_time()
    except (ImportError, OSError):
        return []
    changed = []
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        if name.split(".")[0] in packages and file:
            with contextlib.suppress(OSError):
                if os.stat(file).st_mtime > started:
                    changed.append(name)
    return sorted(changed)


def digest(environment_: dict[str, Any]) -> str:
    """A sha256 of an :func:`environment` report."""
    return hashlib.sha256(json.dumps(environment_, sort_keys=True).encode()).hexdigest()


def differences(expected: dict[str, Any], found: dict[str, Any], limit: int = 6) -> list[str]:
    """What ``found`` (a worker's :func:`environment`) lacks or has otherwise than ``expected``,
    one readable line each, at most ``limit`` lines (then a count of the rest)."""
    lines: list[str] = []
    if found["python"] != expected["python"]:
        lines.append(f"Python {found['python']}, not {expected['python']}")
    for name, version in expected["distributions"].items():
        theirs = found["distributions"].get(name)
        if theirs != version:
            lines.append(f"package {name} {'missing' if theirs is None else theirs}, not {version}")
    for package, files in expected["code"].items():
        theirs = found["code"].get(package) or {}
        if files and not theirs:
            lines.append(f"the project's package {package!r} missing")
            continue
        for path in sorted(set(files) | set(theirs)):
            if path not in theirs:
                lines.append(f"{path} missing")
            elif path not in files:
                lines.append(f"{path} extra")
            elif theirs[path] != files[path]:
                lines.append(f"{path} differs")
    for module in found.get("changed_since_start", []):
        lines.append(f"module {module} changed on disk since the worker started (restart the worker)")
    if len(lines) > limit:
        lines = [*lines[:limit], f"and {len(lines) - limit} more"]
    return lines
